"""``soccerbot reproduce``: the paper's Figures 4-8 and claims C1-C8 in one command.

Runs :func:`learning.reproduce.sweep.run_sweep`: per seed an identification at full keeper
speed, then the fixed-dimension runs k = 1..4, the proposed schedule and the proposed
schedule with Q reset to 0 at each added axis; then ``OUT/figures/*.png`` and
``OUT/REPORT.md``, generated from the result files only. ``--report-only`` regenerates the
figures and the report from the files already in OUT (e.g. after ``soccerbot evaluate`` added
a closed-loop record).
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="run the paper's experiment: figures 4-8, claims C1-C8")
    p.add_argument("--seeds", type=int, default=5, help="independent seeds (default 5)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--quick", action="store_true",
                   help="a small sweep for a first look (~1 min: at most 2 seeds, 300 trials "
                        "per run)")
    p.add_argument("--trials", type=int, default=None,
                   help="training trials per run (default: 10,000; --quick 300; paper 80,000)")
    p.add_argument("--difficulty", type=float, default=None,
                   help="start difficulty of the runs, 0..1 (default 0, the easiest starts; "
                        "1 = the full start distribution)")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (--executor ray)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores; 0 = in this process); with "
                        "ray and no --address: CPUs of the local Ray instance")
    p.add_argument("--variants", default=None,
                   help="comma-separated subset of fixed-k1..fixed-k4,proposed,proposed-reset")
    p.add_argument("--resume", action="store_true", help="keep finished runs already in OUT")
    p.add_argument("--report-only", action="store_true",
                   help="only regenerate figures and REPORT.md from OUT's result files")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learning.reproduce.executors import SweepError, make_executor
    from learning.reproduce.plan import make_plan
    from learning.reproduce.results import ResultError
    from learning.reproduce.sweep import finish, run_sweep

    out = Path(args.out)
    try:
        if args.report_only:
            path = finish(out)
            print(f"wrote {path} and {out / 'figures'}")
            return 0
        variants = args.variants.split(",") if args.variants else None
        plan = make_plan(args.seeds, quick=args.quick, trials=args.trials,
                         first_seed=args.first_seed, variants=variants,
                         difficulty=args.difficulty)
        executor = make_executor(args.executor, args.workers, args.address)
        try:
            summary = run_sweep(plan, out, executor, resume=args.resume)
        finally:
            if hasattr(executor, "shutdown"):
                executor.shutdown()
    except (ValueError, ResultError, SweepError) as err:
        print(f"soccerbot reproduce: error: {err}", file=sys.stderr)
        return 2
    print(f"{summary['runs']} runs in {summary['wall_s']:.0f} s "
          f"(identification {summary['identify_wall_s']:.0f} s); wrote {out / 'REPORT.md'}, "
          f"{out / 'figures'}, {out / 'runs'}")
    return 0
