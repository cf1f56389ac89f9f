"""``soccerbot sim``: run trials in the pybullet world headless (or with ``--gui``).

Each trial starts from a seeded random start (``sim.rules.sample_starts``) and ends on goal,
ball out or time-out; the learner is driven by a ground-truth policy (``scripted`` or
``random``, see ``sim.scripted``) and the keeper by ``sim.keeper`` at ``--keeper-speed``.
Prints each trial's outcome and length and a summary, and writes the summary as JSON to
``<out>/sim_summary.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SUMMARY_NAME = "sim_summary.json"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run trials in the pybullet world with a ground-truth policy")
    p.add_argument("--trials", type=int, default=5, help="number of trials (default 5)")
    p.add_argument("--policy", choices=("random", "scripted"), default="scripted",
                   help="learner policy from ground-truth poses (default scripted)")
    p.add_argument("--keeper-speed", type=float, default=0.0,
                   help="keeper speed as a fraction of vmax, 0..1 (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the starts and the policy")
    p.add_argument("--gui", action="store_true", help="open pybullet's GUI (needs a display)")
    p.add_argument("--out", default="sim-output", help="folder for the JSON summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return world_trials(trials=args.trials, policy=args.policy, keeper_speed=args.keeper_speed,
                      seed=args.seed, gui=args.gui, out=args.out)


def world_trials(trials: int, policy: str, keeper_speed: float, seed: int, gui: bool,
               out: str | Path) -> int:
    """Run ``trials`` trials and report them; returns the exit code (0 ok, 2 bad input).

    Args:
        trials: number of trials (>= 1).
        policy: ``"scripted"`` or ``"random"``.
        keeper_speed: keeper speed, fraction of ``VMAX_MPS`` in [0, 1].
        seed: seeds the world's start generator and the random policy.
        gui: open pybullet's GUI.
        out: folder for ``sim_summary.json`` (created).
    """
    if trials < 1:
        print(f"soccerbot sim: error: --trials must be at least 1, got {trials}", file=sys.stderr)
        return 2
    try:
        from sim.scripted import make_policy, run_trial
        from sim.world import PybulletWorld, SimError, WorldConfig

        config = WorldConfig(keeper_speed=keeper_speed, seed=seed)
        pol = make_policy(policy, seed)
    except ModuleNotFoundError as err:
        if (err.name or "").startswith("pybullet"):
            print("soccerbot sim: error: pybullet is not installed; install the 'sim' extra: "
                  "pip install 'soccerbot[sim]'", file=sys.stderr)
            return 2
        raise
    except ValueError as err:
        print(f"soccerbot sim: error: {err}", file=sys.stderr)
        return 2
    try:
        world = PybulletWorld(config, gui=gui)
    except SimError as err:
        print(f"soccerbot sim: error: {err}", file=sys.stderr)
        return 2
    results = []
    print(f"soccerbot sim: {trials} trial(s), policy {policy}, keeper speed {keeper_speed:.2f} "
          f"vmax, seed {seed}")
    with world:
        for i in range(trials):
            r = run_trial(world, pol)
            results.append(r)
            print(f"trial {i + 1:3d}: {r.outcome:8s} after {r.length_s:5.1f} s, "
                  f"{r.collisions} collision(s)")
    goals = sum(r.outcome == "goal" for r in results)
    with_collision = sum(r.collisions > 0 for r in results)
    summary = {
        "trials": trials, "policy": policy, "keeper_speed": keeper_speed, "seed": seed,
        "goals": goals, "success_rate": goals / trials,
        "trials_with_collision": with_collision, "collision_rate": with_collision / trials,
        "mean_length_s": sum(r.length_s for r in results) / trials,
        "results": [{"outcome": r.outcome, "length_s": round(r.length_s, 3),
                     "collisions": r.collisions, "start": r.start} for r in results],
    }
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / SUMMARY_NAME
    path.write_text(json.dumps(summary, indent=2))
    print(f"summary: {goals}/{trials} goals ({100 * goals / trials:.0f} %), "
          f"{with_collision}/{trials} trials with a collision, "
          f"mean length {summary['mean_length_s']:.1f} s")
    print(f"results written to {path.resolve()}")
    return 0
