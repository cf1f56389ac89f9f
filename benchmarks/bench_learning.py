"""One training run at keeper speed 0: wall time and the learning curve (success measured at
full start difficulty). Target: success > 60 % within 80,000 trials, <= 30 s per run.

``python benchmarks/bench_learning.py [TRIALS]`` (default 80,000; the figures in the issue
are for that). Prints the per-1000-trial success/collision and the final evaluation.
"""

from __future__ import annotations

import sys
import time

from learning.train import TrainConfig, build_model, train


def main(argv: list[str]) -> None:
    trials = int(argv[0]) if argv else 80_000
    t0 = time.perf_counter()
    models, quantiser = build_model(seed=0)
    print(f"model: orders { {o: m.order for o, m in models.items()} } "
          f"({time.perf_counter() - t0:.1f} s)")
    cfg = TrainConfig(trials=trials, max_speed=0.0, dim=4)
    acc = []

    def progress(row):
        acc.append(row)
        if len(acc) % 10 == 0:
            last = acc[-10:]
            s = sum(r["success"] for r in last) / 10
            c = sum(r["collision"] for r in last) / 10
            print(f"trial {row['trial']:6d}: success {100 * s:5.1f}% collision {100 * c:5.1f}%"
                  f" start difficulty {row['difficulty']:.2f}", flush=True)

    res = train(models, quantiser, cfg, progress=progress)
    print(f"run: {trials} trials, {res.steps} steps, {res.wall_s:.1f} s "
          f"({res.steps / res.wall_s:,.0f} steps/s); target <= 30 s for 80,000")
    print(f"final evaluation (full starts, 10 % random): {res.evaluation}")


if __name__ == "__main__":
    main(sys.argv[1:])
