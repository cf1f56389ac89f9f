"""The control loop on the wall clock: 30 Hz, pybullet camera at 320x240, CAN drive.

Default (the robot-like configuration, ``[sim] process = true``): the loop's process holds
what it holds on the robot: the loop, the real ``CanDrive`` (receive thread) on a python-can
``remote`` bus, the camera's capture thread, perception, the scripted controller, safety,
kinematics and the recorder. The pybullet world, stepped in real time, the simulated
motor-controller nodes that move its robot and the camera's renderer run in a child process
(``robot.sim_process.SimProcess``), as the motor controllers and the world are outside the
robot's computer.

``--in-process``: the previous configuration, everything in the loop's process: the world
stepped in real time on a thread (``robot.timing.ThreadedSimClock``), the simulated nodes on
a virtual bus, rendering in a render-only child process (``robot.render_process``) triggered
right after each cycle. The simulator then competes with the loop for the GIL.

Prints: which configuration ran, loop compute per cycle excluding rendering (target
p99 <= 3 ms), period jitter (target p99 <= 1 ms), wake-up lateness, overruns, queue drops,
per-section times, the GIL switch interval, the jitter of an empty loop on the machine just
before (its floor under the current load), the CAN drive's and the child's counters, and
what happened to the real-time priority / CPU pinning request.

    python benchmarks/bench_loop.py [--duration 60] [--in-process] [--drive can|pybullet]
                                    [--capture thread|triggered] [--switch-interval-ms 0.5]
                                    [--record FILE | --no-record] [--rt-priority 20] [--cpu 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot.commands import run as run_command  # noqa: E402
from robot.config import config_from_dict  # noqa: E402
from robot.timing import format_summary  # noqa: E402


def config(args, record: str) -> dict:
    drive = ({"backend": "can_pybullet", "interface": "virtual", "channel": "bench-loop",
              "max_speed_mps": 0.81} if args.drive == "can" else {"backend": "pybullet"})
    return {
        "run": {"clock": "wall", "duration_s": args.duration, "record": record},
        "loop": {"rate_hz": 30.0, "capture": args.capture, "rt_priority": args.rt_priority,
                 "cpu": args.cpu},
        "safety": {"auto_arm": True},
        "drive": drive,
        "camera": {"backend": "pybullet", "width": 320, "height": 240},
        "controller": {"kind": "scripted"},
        "sim": {"keeper_speed": 0.5, "seed": 0, "trial_timeout_s": 3600.0,
                "process": not args.in_process},
    }


def machine_floor(seconds: float) -> dict[str, float]:
    """Period jitter of an empty 30 Hz loop on this machine right now (ms): the floor.

    Nothing else of ours runs; what it shows comes from the rest of the machine (other
    processes, the hypervisor). Same clock and sleep as the loop (``WallClock``).
    """
    import numpy as np

    from robot.timing import WallClock

    clock, period = WallClock(), 33_333_333
    t0 = time.monotonic_ns() + period
    prev, out = None, []
    for k in range(int(seconds * 30)):
        clock.sleep_until(t0 + k * period)
        now = time.monotonic_ns()
        if prev is not None:
            out.append(abs(now - prev - period))
        prev = now
    v = np.array(out) / 1e6
    return {"median": float(np.median(v)), "p99": float(np.percentile(v, 99)),
            "max": float(v.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of loop time")
    ap.add_argument("--in-process", action="store_true",
                    help="the old configuration: the simulator in the loop's process")
    ap.add_argument("--drive", choices=["can", "pybullet"], default="can",
                    help="pybullet = joints set directly (needs --in-process)")
    ap.add_argument("--capture", choices=["thread", "triggered"], default=None,
                    help="capture mode (default: thread with the world in its own process, "
                         "as with a real camera; triggered in-process)")
    ap.add_argument("--switch-interval-ms", type=float, default=None,
                    help="CPython's GIL switch interval during the run "
                         f"(default {run_command.GIL_SWITCH_INTERVAL_S * 1e3:g} ms)")
    ap.add_argument("--floor", type=float, default=5.0,
                    help="seconds of an empty 30 Hz loop first, to show the machine's own "
                         "jitter now (0 = skip)")
    ap.add_argument("--record", default=None, help="MCAP file (default: a temporary file)")
    ap.add_argument("--no-record", action="store_true", help="run without the recorder")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0 = off)")
    ap.add_argument("--cpu", type=int, default=-1, help="pin the loop thread (-1 = off)")
    args = ap.parse_args()
    if args.drive == "pybullet" and not args.in_process:
        ap.error("--drive pybullet sets the joints in this process: add --in-process")
    if args.capture is None:
        args.capture = "triggered" if args.in_process else "thread"
    if args.switch_interval_ms is not None:
        run_command.GIL_SWITCH_INTERVAL_S = args.switch_interval_ms / 1e3
    tmp = tempfile.TemporaryDirectory()
    record = "" if args.no_record else (args.record or os.path.join(tmp.name, "bench.mcap"))
    cfg = config_from_dict(config(args, record))
    where = ("IN-PROCESS (world, CAN nodes and stepping in the loop's process; rendering in a "
             "render child)" if args.in_process else
             "ROBOT-LIKE (world, CAN nodes and camera in their own process; CanDrive on the "
             "python-can remote hub)")
    print(f"bench_loop: {where}", flush=True)
    print(f"  wall clock 30 Hz for {args.duration:g} s, pybullet camera 320x240 ({args.capture} "
          f"capture), drive {args.drive}, recording {'on' if record else 'off'}, GIL switch "
          f"interval {run_command.GIL_SWITCH_INTERVAL_S * 1e3:g} ms; {os.cpu_count()} CPUs, "
          f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"(other processes share them: expect noise)", flush=True)
    if args.floor > 0:
        f = machine_floor(args.floor)
        print(f"machine floor (empty 30 Hz loop, {args.floor:g} s, nothing else of ours "
              f"running): period jitter median {f['median']:.3f} / p99 {f['p99']:.3f} / max "
              f"{f['max']:.3f} ms", flush=True)
    seen = {}

    def on_loop(loop) -> None:
        seen["loop"] = loop
        seen["sim"] = getattr(loop.clock, "sim", None)

    t0 = time.perf_counter()
    result = run_command.run_config(cfg, log=lambda line: print("  " + line, flush=True),
                                    on_loop=on_loop)
    wall = time.perf_counter() - t0
    s = result.summary
    print(format_summary(s))
    c, j = s["compute_excl_capture_ms"], s["jitter_ms"]
    print(f"configuration: {'in-process' if args.in_process else 'robot-like (sim process)'}")
    print(f"loop compute per cycle, excl. rendering: median {c['median']:.3f} ms, p99 "
          f"{c['p99']:.3f} ms (target <= 3 ms): {'MET' if c['p99'] <= 3.0 else 'NOT MET'}")
    print(f"period jitter: p99 {j['p99']:.3f} ms, max {j['max']:.3f} ms (target p99 <= 1 ms): "
          f"{'MET' if j['p99'] <= 1.0 else 'NOT MET'}")
    print(f"overruns {s['overruns']} in {s['cycles']} cycles; wake-up lateness p99 "
          f"{s['lateness_ms']['p99']:.3f} ms; {wall:.1f} s wall; stopped by {result.stopped_by}")
    loop = seen.get("loop")
    if loop is not None and hasattr(loop.drive, "stats"):
        st = loop.drive.stats
        print(f"CAN drive: rx {st.get('rx_frames', 0)} frames, tx {st.get('tx_frames', 0)}, "
              f"faults {st.get('faults', 0)}, rx errors {st.get('rx_errors', 0)}")
    print(f"pybullet imported in the loop's process: {'pybullet' in sys.modules}")
    for note in result.notes or ["real-time priority / pinning: not requested"]:
        print(f"scheduling: {note}")


if __name__ == "__main__":
    main()
