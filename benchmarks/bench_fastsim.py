"""Fast-simulator throughput on one core: trial-steps per second, batched, with and without
the camera features (sim.projection.project_features), for the numba physics kernel (the
default) and the numpy oracle. Target: >= 2,000,000 trial-steps/s."""

from __future__ import annotations

import time

import numpy as np

from sim.fastsim import FastSim


def main() -> None:
    rng = np.random.default_rng(0)
    for physics, n in (("numpy", 8192), ("numba", 1024), ("numba", 8192)):
        sim = FastSim(n, seed=0, physics=physics)
        a = rng.integers(0, 7, n)
        live = np.ones(n, bool)
        sim.step(a)  # compile / load the kernels
        t0 = time.perf_counter()
        reps = 40
        for _ in range(reps):
            sim._physics(a, live)
        phys = reps * n / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        reps = 10
        for _ in range(reps):
            res = sim.step(a)
            sim.reset(mask=res.done)
        full = reps * n / (time.perf_counter() - t0)
        print(f"{physics:5s} batch {n:5d}: physics only {phys / 1e6:6.2f} M trial-steps/s; "
              f"with features {full / 1e6:6.3f} M trial-steps/s (target 2.0)")


if __name__ == "__main__":
    main()
