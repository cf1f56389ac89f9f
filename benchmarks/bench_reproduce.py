"""Benchmark of the reproduction sweep: its parts, timed one by one, with the full sweep's time
projected from them (targets: ``soccerbot reproduce --seeds 5`` <= 15 min on this 2-core
machine, aim 8; ``--quick`` <= 2 min), and optionally the real sweeps.

``python benchmarks/bench_reproduce.py [--profile best] [--seed S] [--variants a,b,..]
[--seeds 5] [--workers 2] [--quick] [--full] [--out DIR] [--skip-parts]``

* Parts (default): one seed's identification (:func:`learning.reproduce.adapter.identify_seed`),
  each variant's training run of the profile's length with its final policy's evaluation grid
  (:func:`learning.reproduce.adapter.train_run`: the run and the grid timed apart), and the
  baselines' grid (:func:`learning.reproduce.adapter.baseline_run`), in this process, one
  after another. The projection schedules ``--seeds`` copies of these tasks as the sweep does
  (identifications first, then the runs in plan order and the baselines, each task to the
  first free worker) on ``--workers`` workers, from the CPU time of each part: what the sweep
  takes on idle cores (process start-up, ~2 s a worker, left out). Variants left out of
  ``--variants`` are projected at the mean cost of the measured ones.
* ``--quick``, ``--full``: the real ``soccerbot reproduce --quick`` / ``--seeds N`` as fresh
  processes (imports and worker start-up included); the full one's output goes to ``--out``.

The machine is shared: wall times include any contention (the load average is printed), so
the CPU time of every part is printed beside its wall time, and the projection uses CPU time.
"""

from __future__ import annotations

import argparse
import heapq
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def timed(args: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (user + system, of the command and all its workers), s."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "robot.cli", *args], cwd=ROOT, check=True,
                   stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def show(name: str, wall: float, cpu: float, target: str) -> None:
    cores = os.cpu_count() or 1
    print(f"{name:<28} {wall:7.1f} s wall  ({target}); CPU {cpu:7.1f} s = "
          f"{cpu / cores:6.1f} s on {cores} idle cores")


class Stopwatch:
    """Wall and CPU (this process) time of a block."""

    def __enter__(self):
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall = time.perf_counter() - self.w0
        self.cpu = time.process_time() - self.c0


def schedule(durations: list[float], workers: int) -> float:
    """Makespan of tasks handed out in order, each to the first free worker (s)."""
    free = [0.0] * max(1, workers)
    for d in durations:
        heapq.heappush(free, heapq.heappop(free) + d)
    return max(free)


def measure_parts(profile_name: str, seed: int, variants: list[str]) -> dict:
    """CPU and wall seconds of one seed's parts of the sweep (see the module docstring)."""
    from learning.profile import Profile
    from learning.reproduce.adapter import baseline_run, identify_seed, train_run
    from learning.reproduce.plan import BASELINES, make_plan

    prof = Profile.load(profile_name)
    plan = make_plan(prof, n_seeds=1, first_seed=seed)
    specs = {s.variant: s for s in plan.runs()}
    with Stopwatch() as c:
        ident = identify_seed(seed, plan.profile)
    parts = {"identify": (c.cpu, c.wall)}
    print(f"identify seed {seed:<14} {c.wall:7.1f} s wall, CPU {c.cpu:7.1f} s", flush=True)
    runs = {}
    for v in variants:
        with Stopwatch() as c:
            rec = train_run(specs[v], ident["files"])["record"]
        # the run and its grid apart: the CPU time split as the record's wall times
        share = rec["wall_s"] / max(rec["wall_s"] + rec["eval_wall_s"], 1e-9)
        tc = c.cpu * share
        runs[v] = {"train": (tc, c.wall * share), "eval": (c.cpu - tc, c.wall * (1 - share)),
                   "steps": rec["steps"]}
        print(f"run {v:<24} {c.wall:7.1f} s wall, CPU {c.cpu:7.1f} s: training {tc:6.1f} s "
              f"CPU ({rec['steps'] / 1e6:5.1f} M steps, {rec['steps'] / tc / 1e6:5.2f} M/s), "
              f"evaluation grid {c.cpu - tc:6.1f} s CPU", flush=True)
    with Stopwatch() as c:
        baseline_run(seed, plan.profile, plan.evaluation, BASELINES, ident["files"])
    parts["baselines"] = (c.cpu, c.wall)
    print(f"baselines ({len(BASELINES)}) {'':<15} {c.wall:7.1f} s wall, CPU {c.cpu:7.1f} s",
          flush=True)
    parts["runs"] = runs
    parts["all_variants"] = [s.variant for s in plan.runs()]
    return parts


def project(parts: dict, seeds: int, workers: int) -> float:
    """The sweep's makespan (s, CPU time) from one seed's parts (see the module docstring)."""
    runs = parts["runs"]
    mean = sum(r["train"][0] + r["eval"][0] for r in runs.values()) / len(runs)
    cost = {v: (runs[v]["train"][0] + runs[v]["eval"][0]) if v in runs else mean
            for v in parts["all_variants"]}
    stage1 = schedule([parts["identify"][0]] * seeds, workers)
    stage2 = schedule([cost[v] for _ in range(seeds) for v in parts["all_variants"]]
                      + [parts["baselines"][0]] * seeds, workers)
    return stage1 + stage2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="best")
    ap.add_argument("--seed", type=int, default=0, help="the seed whose parts are timed")
    ap.add_argument("--variants", default=None, help="comma-separated (default: all)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds of the projected sweep")
    ap.add_argument("--workers", type=int, default=2, help="workers of the projected sweep")
    ap.add_argument("--skip-parts", action="store_true")
    ap.add_argument("--quick", action="store_true", help="also run reproduce --quick")
    ap.add_argument("--full", action="store_true", help="also run the real full sweep")
    ap.add_argument("--out", default=None, help="output folder of the full sweep")
    a = ap.parse_args()
    print(f"cores {os.cpu_count()}, load average at start {os.getloadavg()[0]:.1f}")
    if not a.skip_parts:
        from learning.reproduce.plan import VARIANTS

        variants = a.variants.split(",") if a.variants else list(VARIANTS)
        parts = measure_parts(a.profile, a.seed, variants)
        total = project(parts, a.seeds, a.workers)
        print(f"projected reproduce --seeds {a.seeds} on {a.workers} idle cores: "
              f"{total:7.1f} s = {total / 60:5.1f} min (target <= 15 min, aim 8)")
    with tempfile.TemporaryDirectory() as tmp:
        if a.quick:
            show("reproduce --quick --seeds 5",
                 *timed(["reproduce", "--quick", "--seeds", "5", "--out", f"{tmp}/quick"]),
                 "target <= 120 s")
        if a.full:
            out = a.out or f"{tmp}/full"
            show(f"reproduce --seeds {a.seeds}",
                 *timed(["reproduce", "--seeds", str(a.seeds), "--out", out]),
                 "target <= 900 s, aim 480 s")
            print(f"output in {out}")
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
