"""``soccerbot run``: the control loop on the configured drive, camera and controller.

    soccerbot run --config configs/sim.toml [--record FILE] [--trials N]
                  [--controller scripted|explore|PATH] [--duration S]
                  [--telemetry udpout:HOST:PORT|udpin:HOST:PORT] [--key-file FILE]

``--controller explore`` drives the paper's exploration for identification (random actions
held for random durations, :class:`robot.rule_controllers.ExploreController`); in the simulator it
also puts the keeper at full speed, as identification wants. Record it and hand the log to
``soccerbot identify``.

With ``[run] clock = "sim"`` it runs trials in lock-step with the pybullet world and prints
the success and collision rates; with ``clock = "wall"`` it runs on the wall clock until
SIGINT/SIGTERM (or ``--duration``). Either way it prints the loop's timing figures.
With ``clock = "wall"`` and ``[sim] process = true`` the world, its simulated CAN nodes and
the camera run in a child process (:mod:`robot.sim_process`) and this process holds only
what it holds on the robot: the loop, the CAN drive, the capture thread, the recorder and the
telemetry link.

Signals: SIGINT/SIGTERM end the loop within one cycle; then the motors are stopped, the
drive deactivated and closed, the recording finished, and the program exits with 0.
SIGUSR1 is the local reset of the e-stop latch (on the robot: ``systemctl kill -s USR1
soccerbot``); the ground station cannot clear it.
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the control loop from a config file")
    p.add_argument("--config", required=True, help="robot config (TOML), e.g. configs/sim.toml")
    p.add_argument("--record", default=None,
                   help="record an MCAP log: a folder or a name template such as "
                        "'logs/run-{start:%%Y%%m%%dT%%H%%M%%S}.mcap' (a new file per run), or "
                        "a file name (refused if it exists)")
    p.add_argument("--overwrite", action="store_true",
                   help="let --record FILE replace an existing file")
    p.add_argument("--keep-files", type=int, default=None, metavar="N",
                   help="keep the newest N logs of the --record folder/template")
    p.add_argument("--keep-gib", type=float, default=None, metavar="G",
                   help="keep the newest G GiB of logs of the --record folder/template")
    p.add_argument("--trials", type=int, default=None, help="trials to run (simulator)")
    p.add_argument("--controller", default=None,
                   help="'scripted', 'explore' (random actions for identification; keeper at "
                        "full speed in the simulator), or the path of a trained policy file")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds of loop time (0 = no limit)")
    p.add_argument("--telemetry", default=None, metavar="URL",
                   help="turn the MAVLink link on: udpout:HOST:PORT (send to a ground station "
                        "listening there) or udpin:HOST:PORT (listen)")
    p.add_argument("--key-file", default=None, metavar="FILE",
                   help="MAVLink signing passphrase file (mode 600) for the link")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from logs.errors import LogError
    from robot.assemble import run_config
    from robot.config import apply_overrides, load_config
    from robot.timing import format_summary

    cfg = apply_overrides(load_config(args.config), args.record, args.trials, args.controller,
                          args.duration, args.telemetry, args.key_file, args.overwrite or None,
                          args.keep_files, args.keep_gib)
    try:
        result = run_config(cfg)
    except LogError as err:  # the --record target (exists, bad template, cannot be created)
        print(f"soccerbot run: error: {err}", file=sys.stderr)
        return 2
    if result.trials:
        n = result.trials
        print(f"trials {n}: goals {result.goals} ({100 * result.goals / n:.0f} %), "
              f"collisions {result.collisions} ({100 * result.collisions / n:.0f} %)")
    print(format_summary(result.summary))
    print(f"stopped by: {result.stopped_by}; motors stopped, drive deactivated")
    if result.record:
        print(f"MCAP log: {result.record}")
    sys.stdout.flush()
    return 0
