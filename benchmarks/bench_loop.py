"""The control loop on the wall clock: 30 Hz, pybullet camera at 320x240, CAN drive.

The drive is the real ``CanDrive`` (receive thread) talking to simulated motor-controller
nodes on a python-can virtual bus, which move the pybullet robot; the world is stepped in
real time between cycles (``robot.timing.RealTimeSimClock``); frames are rendered by the
TinyRenderer on the capture thread, triggered right after each cycle so rendering does not
delay the loop's wake-up; perception, the scripted controller, safety, kinematics and the
recorder run as in ``soccerbot run``.

Prints: loop compute per cycle excluding rendering (target p99 <= 3 ms), period jitter
(target p99 <= 1 ms), wake-up lateness, overruns, queue drops, per-section times, and what
happened to the real-time priority / CPU pinning request.

    python benchmarks/bench_loop.py [--duration 60] [--drive can|pybullet] [--record FILE]
                                    [--rt-priority 20] [--cpu 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot.commands.run import run_config  # noqa: E402
from robot.config import config_from_dict  # noqa: E402
from robot.timing import format_summary  # noqa: E402


def config(args, record: str) -> dict:
    drive = ({"backend": "can_pybullet", "interface": "virtual", "channel": "bench-loop",
              "max_speed_mps": 0.81} if args.drive == "can" else {"backend": "pybullet"})
    return {
        "run": {"clock": "wall", "duration_s": args.duration, "record": record},
        "loop": {"rate_hz": 30.0, "capture": "triggered", "rt_priority": args.rt_priority,
                 "cpu": args.cpu},
        "safety": {"auto_arm": True},
        "drive": drive,
        "camera": {"backend": "pybullet", "width": 320, "height": 240},
        "controller": {"kind": "scripted"},
        "sim": {"keeper_speed": 0.5, "seed": 0, "trial_timeout_s": 3600.0},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of loop time")
    ap.add_argument("--drive", choices=["can", "pybullet"], default="can")
    ap.add_argument("--record", default=None, help="MCAP file (default: a temporary file)")
    ap.add_argument("--no-record", action="store_true", help="run without the recorder")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0 = off)")
    ap.add_argument("--cpu", type=int, default=-1, help="pin the loop thread (-1 = off)")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    record = "" if args.no_record else (args.record or os.path.join(tmp.name, "bench.mcap"))
    cfg = config_from_dict(config(args, record))
    print(f"bench_loop: wall clock 30 Hz for {args.duration:g} s, pybullet camera 320x240 "
          f"(triggered capture thread), drive {args.drive}, recording "
          f"{'on' if record else 'off'}; {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} (other processes share them: expect noise)", flush=True)
    t0 = time.perf_counter()
    result = run_config(cfg, log=lambda line: print("  " + line, flush=True))
    wall = time.perf_counter() - t0
    s = result.summary
    print(format_summary(s))
    c, j = s["compute_excl_capture_ms"], s["jitter_ms"]
    print(f"loop compute per cycle, excl. rendering: p99 {c['p99']:.3f} ms "
          f"(target <= 3 ms): {'MET' if c['p99'] <= 3.0 else 'NOT MET'}")
    print(f"period jitter: p99 {j['p99']:.3f} ms (target <= 1 ms): "
          f"{'MET' if j['p99'] <= 1.0 else 'NOT MET'}")
    print(f"wake-up lateness: p99 {s['lateness_ms']['p99']:.3f} ms; cycles {s['cycles']} in "
          f"{wall:.1f} s wall")
    for note in result.notes or ["real-time priority / pinning: not requested"]:
        print(f"scheduling: {note}")


if __name__ == "__main__":
    main()
