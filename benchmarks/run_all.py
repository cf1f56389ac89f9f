"""Run every benchmark in this folder (``bench_*.py``), one after another, each printing its
own figures. ``make bench`` calls this; ``python benchmarks/run_all.py NAME...`` runs some.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: benchmarks run more than once, with these argument lists (default: once, no arguments).
#: bench_learning: the main set-up (profile "best"), then the paper-faithful one beside it.
RUNS = {"bench_learning": (["--profile", "best"], ["--profile", "paper"])}


def main(argv: list[str]) -> int:
    scripts = sorted(HERE.glob("bench_*.py"))
    if argv:
        scripts = [s for s in scripts if any(a in s.stem for a in argv)]
    failed = []
    for script in scripts:
        for extra in RUNS.get(script.stem, ([],)):
            name = " ".join([script.stem, *extra[:2]])
            print(f"\n=== {name} ===", flush=True)
            t0 = time.perf_counter()
            rc = subprocess.call([sys.executable, str(script), *extra], cwd=HERE.parent)
            print(f"--- {name}: exit {rc}, {time.perf_counter() - t0:.1f} s", flush=True)
            if rc:
                failed.append(name)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
