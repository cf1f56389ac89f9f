"""Benchmark of the reproduction sweep: wall time of ``soccerbot reproduce --quick`` (target
<= 2 min) and of ``soccerbot reproduce --seeds 5`` (target <= 15 min, aim 5), each as a fresh
``python -m robot.cli`` process (imports and worker start-up included).

Usage: ``python benchmarks/bench_reproduce.py [--out DIR] [--skip-full] [--skip-quick]``.
The full sweep's output goes to ``DIR`` (default: a temporary folder), so
``--out results`` also regenerates the figures and report the README shows. The machine is
shared: wall-clock figures include any contention (load average printed), so the CPU time
of the command and its workers is printed too; CPU / cores is the wall time on idle cores.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="output folder of the full sweep")
    ap.add_argument("--skip-full", action="store_true")
    ap.add_argument("--skip-quick", action="store_true")
    a = ap.parse_args()
    print(f"cores {os.cpu_count()}, load average at start {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        if not a.skip_quick:
            show("reproduce --quick --seeds 5",
                 *timed(["reproduce", "--quick", "--seeds", "5", "--out", f"{tmp}/quick"]),
                 "target <= 120 s")
        if not a.skip_full:
            out = a.out or f"{tmp}/full"
            show("reproduce --seeds 5", *timed(["reproduce", "--seeds", "5", "--out", out]),
                 "target <= 900 s, aim 300 s")
            print(f"output in {out}")
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
