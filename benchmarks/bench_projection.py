"""Speed of sim.projection.project_features (the fast simulator's observation function) on one
core: scenes per second at N = 1, 1,000, 8,192 and 100,000, before (the former numpy
implementation, kept as the oracle in sim/testing/reference_projection.py) and after (the numba
kernel); plus the kernel's first-call compile time (empty cache) and its cache-load time.

Scenes are the fast simulator's own training-like mix (learner behind the ball, keeper near
the goal) and uniform random poses. Both wall and CPU time (``time.process_time``) are printed:
on a shared machine the CPU figure is the one-core throughput, the wall figure includes waiting.

Usage: ``python benchmarks/bench_projection.py [--quick]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sim.camera import DEFAULT_CAMERA  # noqa: E402
from sim.projection import project_features  # noqa: E402
from sim.testing.reference_projection import reference_project_features  # noqa: E402

TARGET = "target: several M scenes/s (fast simulator >= 2 M trial-steps/s with features)"
_COMPILE_SNIPPET = (
    "import time; t0 = time.perf_counter(); import sim.projection as p; "
    "from sim.camera import DEFAULT_CAMERA as C; t1 = time.perf_counter(); "
    "p.project_features(C, 0.0, 0.0, 0.0, 1.0, 0.0, 2.5, 0.0, 3.1); "
    "print(f'{time.perf_counter() - t1:.3f}')"
)


def _scenes(n: int, kind: str, rng: np.random.Generator) -> list[np.ndarray]:
    def u(lo, hi):
        return rng.uniform(lo, hi, n)

    if kind == "uniform":
        return [u(-3, 3), u(-2, 2), u(-np.pi, np.pi), u(-3, 3), u(-2, 2), u(-3, 3), u(-2, 2),
                u(-np.pi, np.pi)]
    lx, ly, yaw = u(-2.5, 1.5), u(-1.5, 1.5), u(-0.8, 0.8)
    return [lx, ly, yaw, lx + u(0.2, 1.5), ly + u(-0.5, 0.5), u(2.0, 2.9), u(-0.8, 0.8),
            u(-np.pi, np.pi)]


def _rate(fn, args, n: int, budget_s: float) -> tuple[float, float]:
    """(wall, cpu) scenes/s, best of repeated timing blocks within about budget_s."""
    fn(DEFAULT_CAMERA, *args)
    reps = 1
    while True:  # size a block to ~budget/5
        t0 = time.perf_counter()
        for _ in range(reps):
            fn(DEFAULT_CAMERA, *args)
        if time.perf_counter() - t0 > budget_s / 5 or reps > 1e6:
            break
        reps *= 4
    best_wall = best_cpu = 0.0
    for _ in range(3):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(reps):
            fn(DEFAULT_CAMERA, *args)
        w, c = time.perf_counter() - w0, time.process_time() - c0
        best_wall = max(best_wall, reps * n / w)
        best_cpu = max(best_cpu, reps * n / max(c, 1e-9))
    return best_wall, best_cpu


def _compile_times() -> tuple[float, float]:
    """Seconds of the first call in a fresh process: with an empty cache, then cached."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = []
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], cwd=ROOT, env=env,
                                 capture_output=True, text=True, check=True)
            out.append(float(res.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter timing blocks")
    opts = ap.parse_args()
    budget = 0.5 if opts.quick else 1.5
    cold, warm = _compile_times()
    print(f"numba kernel: first call {cold:.1f} s with an empty cache (compile), "
          f"{warm:.2f} s with the cache (load)")
    print(TARGET)
    rng = np.random.default_rng(0)
    for kind in ("training-like", "uniform"):
        print(f"\n{kind} scenes             before (numpy)          after (numba)     speed-up")
        print("      N        wall M/s   cpu M/s     wall M/s   cpu M/s      (cpu)")
        for n in (1, 1_000, 8_192, 100_000):
            args = _scenes(n, kind, rng)
            bw, bc = _rate(reference_project_features, args, n, budget)
            aw, ac = _rate(project_features, args, n, budget)
            print(f"{n:7d}   {bw / 1e6:9.4f} {bc / 1e6:9.4f}   {aw / 1e6:9.3f} {ac / 1e6:9.3f}"
                  f"   {ac / bc:8.1f}x")


if __name__ == "__main__":
    main()
