"""Command-line options shared by ``soccerbot train`` and ``benchmarks/bench_learning.py``:
the world, the identification and the named departures of a training run.

``add_setup_options(parser)`` adds them; ``identify_kwargs(args)`` and ``config_kwargs(args)``
turn the parsed values into arguments of :func:`learning.train.build_model` and
:class:`learning.train.TrainConfig` (a bad value raises ``ValueError`` saying what to write).
"""

from __future__ import annotations

import argparse

from learning.qlearning import ALPHA
from learning.quantiser import RULES


def add_setup_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pocket", action="store_true",
                   help="the ball-pocket world (identification and training)")
    p.add_argument("--identify-starts", choices=("full", "mixed"), default="full",
                   help="where the identification explores from: the full starts (default) "
                        "or the easy-mission starts too (learning.train.build_model)")
    p.add_argument("--identify-trials", type=int, default=None,
                   help="exploration trials for the identification (default: build_model's, "
                        "600; the best set-up uses 2000, learning/EXPERIMENTS.md 10.8)")
    p.add_argument("--thresholds", choices=RULES, default="tercile",
                   help="the quantiser's threshold rule (default tercile)")
    p.add_argument("--hold-on", default=None,
                   help="departure: leading components whose change ends a held action, "
                        "e.g. 'ball=1,goal=2' (default: any change of the discrete state)")
    p.add_argument("--lem-levels", default=None,
                   help="easy-mission start difficulties, comma-separated "
                        "(default 0,0.25,0.5,0.75,1)")
    p.add_argument("--lem-max-trials", type=int, default=4000,
                   help="easy missions: trials at a level before moving on anyway")
    p.add_argument("--alpha", type=float, default=ALPHA,
                   help=f"learning rate (the paper's {ALPHA})")
    p.add_argument("--alpha-end", type=float, default=None,
                   help="departure: learning rate falling linearly from --alpha to this")


def identify_kwargs(args: argparse.Namespace) -> dict:
    out = {"starts": args.identify_starts, "thresholds": args.thresholds,
           "pocket": args.pocket}
    if args.identify_trials is not None:
        out["n_trials"] = args.identify_trials
    return out


def config_kwargs(args: argparse.Namespace) -> dict:
    from learning.policy import parse_hold_on  # numba kernels: not at the CLI's start-up

    out = {"pocket": args.pocket, "hold_on": parse_hold_on(args.hold_on),
           "alpha": args.alpha, "alpha_end": args.alpha_end,
           "lem_max_trials": args.lem_max_trials}
    if args.lem_levels is not None:
        try:
            out["lem_levels"] = tuple(float(x) for x in args.lem_levels.split(","))
        except ValueError:
            raise ValueError(f"--lem-levels: expected comma-separated numbers like "
                             f"'0,0.5,1', got {args.lem_levels!r}") from None
    return out
