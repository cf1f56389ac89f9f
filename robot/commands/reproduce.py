"""``soccerbot reproduce``: the paper's Figures 4-8 and claims C1-C8 in one command.

Runs :func:`learning.reproduce.sweep.run_sweep` for a learner set-up (``--profile``, default
``best``): per seed an identification from its own exploration at full keeper speed, then the
fixed-dimension runs k = 1..4, the proposed schedule, the proposed schedule with Q reset to 0
at each added axis, and the premise's baselines (the same learner at keeper speed 0 only, and
directly at 0.2 and at 0.4), each run's final policy evaluated at every keeper speed beside the
controllers that learn nothing; then ``OUT/figures/*.png``, ``OUT/REPORT.md`` and
``OUT/summary.json``, generated from the result files only. ``--report-only`` regenerates them
from the files already in OUT (e.g. after ``soccerbot evaluate`` added a closed-loop record,
or after an ablation sweep was written to ``OUT/ablation/<profile>``).
"""

from __future__ import annotations

import argparse
import sys

from learning.options import add_profile_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="run the paper's experiment: figures 4-8, claims C1-C8")
    p.add_argument("--seeds", type=int, default=5, help="independent seeds (default 5)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--quick", action="store_true",
                   help="a first look in about a minute: at most 2 seeds, 300 trials per run, "
                        "a small evaluation (too short for any claim: they read 'no data')")
    p.add_argument("--eval-trials", type=int, default=None,
                   help="evaluation trials per keeper speed and mode (default 2,000)")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (--executor ray)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores; 0 = in this process); with "
                        "ray and no --address: CPUs of the local Ray instance")
    p.add_argument("--variants", default=None,
                   help="comma-separated subset of the variants (learning/reproduce/plan.py)")
    p.add_argument("--resume", action="store_true", help="keep finished runs already in OUT")
    p.add_argument("--report-only", action="store_true",
                   help="only regenerate figures, REPORT.md and summary.json from OUT's files")
    add_profile_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learning.options import profile_from_args
    from learning.reproduce.executors import SweepError, make_executor
    from learning.reproduce.plan import make_plan
    from learning.reproduce.results import ResultError
    from learning.reproduce.sweep import finish, run_sweep

    out = Path(args.out)
    try:
        if args.report_only:
            path = finish(out)
            print(f"wrote {path}, {out / 'summary.json'} and {out / 'figures'}")
            return 0
        variants = args.variants.split(",") if args.variants else None
        plan = make_plan(profile_from_args(args), args.seeds, quick=args.quick,
                         first_seed=args.first_seed, variants=variants,
                         eval_trials=args.eval_trials)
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
          f"{out / 'summary.json'}, {out / 'figures'}, {out / 'runs'}")
    return 0
