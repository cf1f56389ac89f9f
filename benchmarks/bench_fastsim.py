"""Fast-simulator throughput on one core: trial-steps per second, batched, with and without
the camera features (sim.projection.project_features), for the numba physics kernel (the
default) and the numpy oracle. Target: >= 2,000,000 trial-steps/s with the features.

"With features" is the loop a user writes: ``step`` (physics, collision test, events, the
features of the trials that ran) and ``reset(mask=done)`` (new starts for the trials that
ended), at keeper speed 0 with random actions, in the flat world and in the main set-up's
(ball pocket, guard keeper). The machine is shared: each figure is the best of several
timing blocks, in CPU time of this process (its one-core throughput) beside wall time.
"""

from __future__ import annotations

import time

import numpy as np

import sim.testing.numpy_physics  # noqa: F401  (registers the numpy oracle as physics="numpy")
from sim.fastsim import FastSim


def rate(fn, trials: int, blocks: int = 5, budget_s: float = 0.4) -> tuple[float, float]:
    """(CPU, wall) trial-steps/s of ``fn`` (one call = ``trials`` trial-steps), best block."""
    fn()
    reps = 1
    while True:  # size a block to about budget_s
        t0 = time.process_time()
        for _ in range(reps):
            fn()
        if time.process_time() - t0 > budget_s / 4 or reps > 10_000:
            break
        reps *= 4
    best_cpu = best_wall = 0.0
    for _ in range(blocks):
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(reps):
            fn()
        c, w = time.process_time() - c0, time.perf_counter() - w0
        best_cpu, best_wall = max(best_cpu, reps * trials / c), max(best_wall, reps * trials / w)
    return best_cpu, best_wall


def measure(physics: str, n: int, pocket: bool, keeper: str, a: np.ndarray) -> None:
    sim = FastSim(n, seed=0, physics=physics, pocket=pocket, keeper=keeper)
    live = np.ones(n, bool)
    sim.step(a)  # compile / load the kernels

    def full():
        res = sim.step(a)
        sim.reset(mask=res.done)

    phys, _ = rate(lambda: sim._physics(a, live), n, blocks=3)
    cpu, wall = rate(full, n)
    world = "pocket, guard keeper" if pocket else "flat, box keeper"
    print(f"{physics:5s} batch {n:5d} ({world}): physics only {phys / 1e6:5.2f} M "
          f"trial-steps/s; with features {cpu / 1e6:5.2f} M trial-steps/s CPU "
          f"({wall / 1e6:5.2f} M wall) (target 2.0)")


def main() -> None:
    rng = np.random.default_rng(0)
    for physics, n, pocket, keeper in (("numpy", 8192, False, "box"), ("numba", 1024, False, "box"),
                                       ("numba", 8192, False, "box"),
                                       ("numba", 1024, True, "guard")):
        measure(physics, n, pocket, keeper, rng.integers(0, 7, n))


if __name__ == "__main__":
    main()
