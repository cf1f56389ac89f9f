"""``soccerbot train``: one training run on the fast simulator, with a progress line.

The run is the learner set-up's (``--profile``, default ``best``; :mod:`learning.profile`):
its world, learner, departures and schedule, each overridable by an option. ``--model
MODEL`` is a model folder (per-object CVA models + the quantiser's thresholds);
``--identify`` builds it first, from the profile's exploration in the fast simulator at
keeper speed 1.0, when it does not exist. The run writes ``RUN/result.json`` (per-100-trial
bins, every change of speed/dimension, the final evaluation) and ``RUN/policy.npz`` (the
policy with its model).
"""

from __future__ import annotations

import argparse
import sys

from learning.options import add_profile_options, profile_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the shooting policy on the fast simulator")
    p.add_argument("--model", required=True, help="model folder (see --identify)")
    p.add_argument("--identify", action="store_true",
                   help="build the model folder from exploration data if it does not exist")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-lem", action="store_true", help="no easy-missions start schedule")
    add_profile_options(p)
    p.add_argument("--out", required=True, help="run folder for result.json and policy.npz")
    p.set_defaults(func=run)


def _bar(row: dict, total: int) -> str:
    done = row["trial"] / total
    filled = int(30 * done)
    return (f"\r[{'#' * filled}{'.' * (30 - filled)}] {row['trial']:>6}/{total} "
            f"success {100 * row['success']:5.1f}% collision {100 * row['collision']:5.1f}% "
            f"speed {row['speed']:.1f} dim {row['dim']} start {row['difficulty']:.2f}")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learning.train import build_model, load_model, save_model, train

    model = Path(args.model)
    try:
        profile = profile_from_args(args)
        cfg = profile.train_config(args.seed, lem=not args.no_lem)
        if not model.exists() and args.identify:
            print(f"identifying the model from exploration data ({profile.name} profile) -> "
                  f"{model}", flush=True)
            save_model(model, *build_model(seed=args.seed, **profile.identify_kwargs()))
        models, quantiser = load_model(model)
        print(f"profile {profile.name}: {cfg.mode} schedule from keeper dimension {cfg.dim}, "
              f"{cfg.trials} trials, world pocket={cfg.pocket} keeper={cfg.keeper}", flush=True)
        result = train(models, quantiser, cfg,
                       progress=lambda row: print(_bar(row, cfg.trials), end="", flush=True))
    except ValueError as err:
        print(f"\nsoccerbot train: error: {err}", file=sys.stderr)
        return 2
    path = result.save(args.out)
    ev = result.evaluation
    print(f"\n{result.steps} steps in {result.wall_s:.1f} s; evaluation at speed "
          f"{ev.get('speed')}: success {100 * ev.get('success', float('nan')):.1f}%, "
          f"collision {100 * ev.get('collision', float('nan')):.1f}%; wrote {path}")
    return 0
