"""One training run at keeper speed 0: wall time, the learning curve and the success rate
measured from the full start distribution. Targets (issue 7): success > 60 % within 80,000
trials, <= 30 s per run.

``python benchmarks/bench_learning.py [--trials N] [--learner modular|plain] [--lam L]
[--alpha A] [--escape] [--model FOLDER] [--png PATH] [--pocket] [--identify-starts
full|mixed] [--identify-trials N] [--thresholds tercile|kmeans] [--hold-on ball=1,goal=2]
[--lem-levels 0,0.1,...,1] [--lem-max-trials N] [--alpha-end A]``. Without options: the
paper-faithful set-up (about 2 %). ``python benchmarks/bench_learning.py
@configs/best-setup.args --seed S`` reads the best set-up's options from that file
(``learning/EXPERIMENTS.md`` section 10.8: 64-69 % on six seeds). The curve's training bins
are at the easy-missions start difficulty of the moment (shown); the dots are frozen-policy
evaluations (10 % random actions) from the FULL start distribution, every ``--eval-every``
trials. The PNG goes to ``benchmarks/out/learning_curve.png`` by default.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from learning.options import add_setup_options, config_kwargs, identify_kwargs
from learning.train import TrainConfig, build_model, load_model, save_model, train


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


def main() -> None:
    ap = argparse.ArgumentParser(fromfile_prefix_chars="@")  # @configs/best-setup.args
    ap.add_argument("--trials", type=int, default=80_000)
    ap.add_argument("--learner", default="modular", choices=("modular", "plain"))
    ap.add_argument("--lam", type=float, default=None)
    ap.add_argument("--dim", type=int, default=4)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--escape", action="store_true",
                    help="evaluate the frozen policy with the hold-cap escape (eval_escape)")
    ap.add_argument("--model", default=None, help="model folder (built and saved if missing)")
    add_setup_options(ap)
    ap.add_argument("--png", default="benchmarks/out/learning_curve.png")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.model and Path(args.model).exists():
        models, quantiser = load_model(args.model)
    else:
        models, quantiser = build_model(seed=0, **identify_kwargs(args))
        if args.model:
            save_model(args.model, models, quantiser)
    print(f"model: orders { {o: m.order for o, m in models.items()} } "
          f"({time.perf_counter() - t0:.1f} s)")
    cfg = TrainConfig(trials=args.trials, max_speed=0.0, dim=args.dim, learner=args.learner,
                      lam=args.lam, batch=args.batch, seed=args.seed,
                      eval_every=args.eval_every, eval_escape=args.escape,
                      **config_kwargs(args))
    acc = []

    def progress(row):
        acc.append(row)
        if len(acc) % 20 == 0:
            last = acc[-20:]
            s = sum(r["success"] for r in last) / 20
            c = sum(r["collision"] for r in last) / 20
            print(f"trial {row['trial']:6d}: success {100 * s:5.1f}% collision {100 * c:5.1f}%"
                  f" start difficulty {row['difficulty']:.2f}", flush=True)

    res = train(models, quantiser, cfg, progress=progress)
    for e in res.evals:
        print(f"eval at trial {e['trial']}: full starts, 10 % random: success "
              f"{100 * e['success']:.1f}% collision {100 * e['collision']:.1f}%")
    print(f"run: {args.trials} trials, {res.steps} steps, {res.wall_s:.1f} s training "
          f"({res.steps / res.wall_s:,.0f} steps/s); target <= 30 s for 80,000")
    print(f"final evaluation (full starts, 10 % random): {res.evaluation}")
    title = (f"{args.learner} Q, lam={args.lam}, alpha={cfg.alpha}, escape={args.escape}, "
             f"alpha_end={args.alpha_end}, identification {args.identify_starts} starts "
             f"x {args.identify_trials or 'default'} trials,\nhold_on={args.hold_on}, "
             f"pocket={args.pocket}, "
             f"dim {args.dim}, keeper "
             f"speed 0, seed {args.seed}: final {100 * res.evaluation['success']:.1f}% "
             "from full starts")
    plot(res, Path(args.png), title)
    print(f"curve: {args.png}")


if __name__ == "__main__":
    main()
