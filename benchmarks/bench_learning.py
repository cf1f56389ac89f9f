"""One training run of a learner set-up (``--profile``, default ``best``): its wall time, its
learning curve and the final policy's success from the full start distribution.

``python benchmarks/bench_learning.py [--profile best|paper|FILE] [--seed S] [profile
overrides, see learning/options.py] [--model FOLDER] [--eval-every N] [--png PATH]``. Every
setting is the profile's unless an option overrides it; nothing is set here in code. The seed
selects the model too: each seed identifies its own model from its own exploration (a
``--model`` folder is reused when it exists). Targets: one 80,000-trial run <= 25 s (target
10 s). The curve's training bins are at the easy-missions start difficulty of the moment
(shown); the dots are frozen-policy evaluations (10 % random actions) from the FULL start
distribution at the keeper speed of the moment, every ``--eval-every`` trials. The PNG goes to
``benchmarks/out/learning_curve_<profile>.png`` by default.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from learning.options import add_profile_options, profile_from_args
from learning.train import build_model, load_model, save_model, train


def plot(res, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    b = res.bins
    t = np.array([r["trial"] for r in b])
    s = np.array([r["success"] for r in b])
    c = np.array([r["collision"] for r in b])
    d = np.array([r["difficulty"] for r in b])
    k = 10

    def smooth(x):  # centred mean; at the ends over the bins there are (no zero padding)
        w = np.ones(k)
        return np.convolve(x, w, mode="same") / np.convolve(np.ones(len(x)), w, mode="same")

    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t, 100 * smooth(s), label="shoot (training, per 100, smoothed over 1000)")
    ax.plot(t, 100 * smooth(c), label="collision (training)")
    ax.plot(t, 100 * d, "k:", label="start difficulty x 100 (easy missions)")
    if res.evals:
        ax.plot([e["trial"] for e in res.evals], [100 * e["success"] for e in res.evals], "o-",
                label="shoot, frozen policy, full starts")
    ax.axhline(60, color="grey", lw=0.5)
    ax.set_xlabel("trial")
    ax.set_ylabel("percent")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, bbox_inches="tight")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--model", default=None, help="model folder (built and saved if missing)")
    ap.add_argument("--png", default=None)
    add_profile_options(ap)
    return ap


def main() -> None:
    args = build_parser().parse_args()
    profile = profile_from_args(args)
    t0 = time.perf_counter()
    if args.model and Path(args.model).exists():
        models, quantiser = load_model(args.model)
    else:
        models, quantiser = build_model(seed=args.seed, **profile.identify_kwargs())
        if args.model:
            save_model(args.model, models, quantiser)
    print(f"profile {profile.name}; model of seed {args.seed}: orders "
          f"{ {o: m.order for o, m in models.items()} } ({time.perf_counter() - t0:.1f} s)")
    cfg = profile.train_config(args.seed, eval_every=args.eval_every)
    acc = []

    def progress(row):
        acc.append(row)
        if len(acc) % 20 == 0:
            last = acc[-20:]
            s = sum(r["success"] for r in last) / 20
            c = sum(r["collision"] for r in last) / 20
            print(f"trial {row['trial']:6d}: success {100 * s:5.1f}% collision {100 * c:5.1f}%"
                  f" start difficulty {row['difficulty']:.2f} speed {row['speed']:.1f} "
                  f"dim {row['dim']}", flush=True)

    res = train(models, quantiser, cfg, progress=progress)
    for e in res.evals:
        print(f"eval at trial {e['trial']}: full starts, 10 % random, keeper speed "
              f"{e['speed']:.1f}: "
              f"success {100 * e['success']:.1f}% collision {100 * e['collision']:.1f}%")
    print(f"run: {cfg.trials} trials, {res.steps} steps, {res.wall_s:.1f} s training "
          f"({res.steps / res.wall_s:,.0f} steps/s); target <= 25 s (10 s) for 80,000")
    for c in res.changes[1:]:
        print(f"  change at trial {c['trial']}: speed {c['speed']:.1f} dim {c['dim']} "
              f"({c['reason']})")
    ev = res.evaluation
    print(f"final evaluation (full starts, keeper speed {ev['speed']:.1f}, 10 % random): "
          f"success {100 * ev['success']:.1f}% collision {100 * ev['collision']:.1f}%")
    png = Path(args.png or f"benchmarks/out/learning_curve_{profile.name}.png")
    plot(res, png, f"profile {profile.name}, seed {args.seed}: {cfg.mode} from dim {cfg.dim}, "
                   f"final speed {ev['speed']:.1f}, {100 * ev['success']:.1f}% from full starts")
    print(f"curve: {png}")


if __name__ == "__main__":
    main()
