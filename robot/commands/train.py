"""``soccerbot train``: one training run on the fast simulator, with a progress line.

``--model MODEL`` is a model folder (per-object CVA models + the quantiser's thresholds);
``--identify`` builds it first from exploration in the fast simulator at keeper speed 1.0 when
it does not exist. The run writes ``RUN/result.json`` (per-100-trial bins, every change of
speed/dimension, the final evaluation) and ``RUN/policy.npz`` (the policy with its model).
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the shooting policy on the fast simulator")
    p.add_argument("--model", required=True, help="model folder (see --identify)")
    p.add_argument("--identify", action="store_true",
                   help="build the model folder from exploration data if it does not exist")
    p.add_argument("--identify-starts", choices=("full", "mixed"), default="full",
                   help="with --identify: explore from the full starts (default) or from the "
                        "easy-mission starts too")
    p.add_argument("--thresholds", choices=("tercile", "kmeans"), default="tercile",
                   help="with --identify: the quantiser's threshold rule")
    p.add_argument("--pocket", action="store_true",
                   help="the ball-pocket world (for --identify and the training run)")
    p.add_argument("--mode", choices=("fixed", "proposed"), default="fixed")
    p.add_argument("--dim", type=int, default=1, help="(starting) keeper state dimension")
    p.add_argument("--trials", type=int, default=80_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=1024, help="trials simulated at once")
    p.add_argument("--max-speed", type=float, default=1.0, help="top of the speed schedule")
    p.add_argument("--no-lem", action="store_true", help="no easy-missions start schedule")
    p.add_argument("--learner", choices=("modular", "plain"), default="modular",
                   help="the paper's modular Q (default) or one plain Q over the full state")
    p.add_argument("--lam", type=float, default=None,
                   help="departure: offline lambda-returns with this lambda (default: the "
                        "paper's one-step Q-learning)")
    p.add_argument("--hold-on", default=None,
                   help="departure: leading components whose change ends a held action, "
                        "e.g. 'ball=1,goal=2' (default: any change of the discrete state)")
    p.add_argument("--lem-levels", default=None,
                   help="easy-mission start difficulties, comma-separated "
                        "(default 0,0.25,0.5,0.75,1)")
    p.add_argument("--lem-max-trials", type=int, default=4000,
                   help="easy missions: trials at a level before moving on anyway")
    p.add_argument("--alpha", type=float, default=0.05, help="learning rate (the paper's 0.05)")
    p.add_argument("--alpha-end", type=float, default=None,
                   help="departure: learning rate falling linearly from --alpha to this")
    p.add_argument("--out", required=True, help="run folder for result.json and policy.npz")
    p.set_defaults(func=run)


def _bar(row: dict, total: int) -> str:
    done = row["trial"] / total
    filled = int(30 * done)
    return (f"\r[{'#' * filled}{'.' * (30 - filled)}] {row['trial']:>6}/{total} "
            f"success {100 * row['success']:5.1f}% collision {100 * row['collision']:5.1f}% "
            f"speed {row['speed']:.1f} dim {row['dim']} start {row['difficulty']:.2f}")


def _levels(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--lem-levels: expected comma-separated numbers like "
                         f"'0,0.5,1', got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learning.policy import parse_hold_on
    from learning.train import TrainConfig, build_model, load_model, save_model, train

    if args.trials < 1:
        print("soccerbot train: error: --trials must be >= 1", file=sys.stderr)
        return 2
    model = Path(args.model)
    try:
        if not model.exists() and args.identify:
            print(f"identifying the model from exploration data -> {model}", flush=True)
            save_model(model, *build_model(seed=args.seed, starts=args.identify_starts,
                                           thresholds=args.thresholds, pocket=args.pocket))
        models, quantiser = load_model(model)
        levels = {} if args.lem_levels is None else {
            "lem_levels": _levels(args.lem_levels)}
        cfg = TrainConfig(mode=args.mode, dim=args.dim, trials=args.trials, seed=args.seed,
                          batch=args.batch, max_speed=args.max_speed, lem=not args.no_lem,
                          learner=args.learner, lam=args.lam, pocket=args.pocket,
                          hold_on=parse_hold_on(args.hold_on), alpha=args.alpha,
                          alpha_end=args.alpha_end,
                          lem_max_trials=args.lem_max_trials, **levels)
        result = train(models, quantiser, cfg,
                       progress=lambda row: print(_bar(row, args.trials), end="", flush=True))
    except ValueError as err:
        print(f"\nsoccerbot train: error: {err}", file=sys.stderr)
        return 2
    path = result.save(args.out)
    ev = result.evaluation
    print(f"\n{result.steps} steps in {result.wall_s:.1f} s; evaluation at speed "
          f"{ev.get('speed')}: success {100 * ev.get('success', float('nan')):.1f}%, "
          f"collision {100 * ev.get('collision', float('nan')):.1f}%; wrote {path}")
    return 0
