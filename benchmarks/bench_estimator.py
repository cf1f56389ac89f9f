"""Per-step cost of the online CVA state estimators (target < 20 us for n = 10, l = 10, q = 20).

Prints microseconds per ``StateEstimator.update`` (and ``update`` + ``predict``) and per
``BatchStateEstimator.update`` for several batch sizes (also per stream). Run:
``python benchmarks/bench_estimator.py``. Figures are noisy on a shared machine.
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from learning import cva  # noqa: E402
from learning import testing as cs  # noqa: E402
from learning.estimator import BatchStateEstimator, StateEstimator  # noqa: E402


def main() -> int:
    rng = np.random.default_rng(0)
    sys_ = cs.random_system(10, 2, 20, rng)
    us, ys = cs.make_trials(sys_, 2, 3000, rng)
    model = cva.identify(us, ys, lag=10, order=10)
    print(f"model: n = {model.order}, l = {model.lag}, m = 2, q = 20")
    est = StateEstimator(model)
    u, y = us[0][5], ys[0][5]
    reps = 200_000
    best = min(timeit.repeat(lambda: est.update(u, y), number=reps, repeat=5)) / reps
    print(f"StateEstimator.update:            {best * 1e6:6.2f} us/step (best of 5)")

    def both():
        est.update(u, y)
        est.predict(u)

    best2 = min(timeit.repeat(both, number=reps, repeat=5)) / reps
    print(f"StateEstimator.update + predict:  {best2 * 1e6:6.2f} us/step")
    for batch in (1, 64, 1024, 8192):
        b = BatchStateEstimator(model, batch)
        ub = np.repeat(u[None], batch, 0)
        yb = np.repeat(y[None], batch, 0)
        n = max(20, 200_000 // batch)
        t = min(timeit.repeat(lambda b=b, ub=ub, yb=yb: b.update(ub, yb), number=n,
                              repeat=3)) / n
        print(f"BatchStateEstimator B = {batch:>5}:   {t * 1e6:9.1f} us/step "
              f"({t * 1e9 / batch:7.1f} ns per stream)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
