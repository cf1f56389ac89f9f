"""``soccerbot demo``: the main job on the embedded default (the simulator).

Until the learning stack lands, it runs scripted trials in the pybullet world.
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on the simulator and say where results went")
    p.add_argument("--out", default="demo-output", help="folder for the results")
    p.add_argument("--trials", type=int, default=5, help="trials to run")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from robot.commands import sim

    return sim.run_trials(trials=args.trials, policy="scripted", keeper_speed=0.0, seed=0,
                          gui=False, out=args.out)
