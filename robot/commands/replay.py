"""``soccerbot replay FILE [--json OUT] [--input auto|perception|recorded]``.

Re-runs perception on the recorded frames, then the estimator, the quantiser and the policy on
the recorded decisions, and compares every stage with what the robot recorded
(:mod:`robot.replay`). Prints the figures; ``--json OUT`` writes them as JSON. Exit status 2
with a one-line error for a file it cannot replay.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="re-run perception, estimator, quantiser and policy on a "
                                      "recording and compare each stage with it")
    p.add_argument("file", help="an .mcap recording of `soccerbot run --record`")
    p.add_argument("--json", default=None, metavar="OUT", help="also write the figures here")
    p.add_argument("--input", choices=("auto", "perception", "recorded"), default="auto",
                   help="features for the estimator: re-perceived from the frames, the "
                        "recorded ones, or auto (perception when every decision's frame is "
                        "in the log losslessly)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from logs.errors import LogError
    from robot.replay import ReplayError, replay_log

    try:
        report = replay_log(args.file, args.input)
    except (LogError, ReplayError, FileNotFoundError) as err:
        print(f"soccerbot replay: error: {err}", file=sys.stderr)
        return 2
    print(report.format())
    if args.json:
        Path(args.json).write_text(json.dumps(report.to_json(), indent=1))
        print(f"figures written to {args.json}")
    return 0
