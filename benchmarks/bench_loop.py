"""The control loop on the wall clock: 30 Hz, pybullet camera at 320x240, CAN drive.

Default (the robot-like configuration, ``[sim] process = true``): the loop's process holds
what it holds on the robot: the loop, the real ``CanDrive`` (receive thread) on a python-can
``remote`` bus, the camera's capture thread, perception, the scripted controller, safety,
kinematics and the recorder (everything of ``robot.record``, CAN frames included). The
pybullet world, stepped in real time, the simulated motor-controller nodes that move its robot
and the camera's renderer run in a child process (``robot.sim_process.SimProcess``), as the
motor controllers and the world are outside the robot's computer.

``--in-process``: everything in the loop's process: the world stepped in real time on a thread
(``robot.timing.ThreadedSimClock``), the simulated nodes on a virtual bus, rendering in a
render-only child process (``robot.render_process``) triggered right after each cycle.

The figures, with their targets as ratios to this machine's floor (it moves from run to run):

* the floor: the period jitter of an empty loop at 30 Hz, measured in the same run just
  before the loop starts (``[run] floor_s``);
* the loop's period jitter, target p99 <= floor p99 + 1 ms;
* compute per cycle in the loop thread's CPU time (no rendering: the camera's renderer is in
  another process), target p99 <= 3 ms; and the same in wall time;
* perception per frame inside the loop against perception alone, in the same process after
  the run on frames of the run (thread CPU and wall time): what the loop's other threads
  (capture, recorder, CAN receive) cost perception;
* ``--compare-recording``: the whole run twice, without and with recording, and the ratio of
  the compute per cycle (target <= 1.10).

    python benchmarks/bench_loop.py [--duration 60] [--in-process] [--drive can|pybullet]
                                    [--capture thread|triggered] [--switch-interval-ms 0.5]
                                    [--record FILE | --no-record | --compare-recording]
                                    [--floor 5] [--rt-priority 20] [--cpu 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robot.commands import run as run_command  # noqa: E402
from robot.config import config_from_dict  # noqa: E402
from robot.timing import format_summary  # noqa: E402

JITTER_MARGIN_MS = 1.0
COMPUTE_P99_MS = 3.0
RECORDING_OVERHEAD = 1.10


def config(args, record: str) -> dict:
    drive = ({"backend": "can_pybullet", "interface": "virtual", "channel": "bench-loop",
              "max_speed_mps": 0.81} if args.drive == "can" else {"backend": "pybullet"})
    return {
        "run": {"clock": "wall", "duration_s": args.duration, "record": record,
                "floor_s": args.floor},
        "loop": {"rate_hz": 30.0, "capture": args.capture, "rt_priority": args.rt_priority,
                 "cpu": args.cpu, "record_can_frames": args.drive == "can",
                 "pace_helpers": not args.no_pace},
        "safety": {"auto_arm": True},
        "drive": drive,
        "camera": {"backend": "pybullet", "width": 320, "height": 240},
        "controller": {"kind": "scripted"},
        "sim": {"keeper_speed": 0.5, "seed": 0, "trial_timeout_s": 3600.0,
                "process": not args.in_process},
    }


class FrameKeeper:
    """Wraps perception; keeps a copy of every 10th frame (60 at most) for the 'alone' run."""

    def __init__(self) -> None:
        from perception import extract_features

        self.extract = extract_features
        self.frames: list[np.ndarray] = []
        self._n = 0

    def __call__(self, image: np.ndarray):
        self._n += 1
        if self._n % 10 == 0 and len(self.frames) < 60:
            self.frames.append(image.copy())
        return self.extract(image)


def perception_alone(extract, frames: list[np.ndarray], repeats: int = 5) -> dict:
    """Per-frame perception, ms (median / p99 in thread CPU and wall time), nothing else of
    ours running."""
    for f in frames[:5]:
        extract(f)
    cpu, wall = [], []
    for _ in range(repeats):
        for f in frames:
            t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            extract(f)
            wall.append(time.perf_counter_ns() - t0)
            cpu.append(time.thread_time_ns() - c0)
    c, w = np.array(cpu) / 1e6, np.array(wall) / 1e6
    return {"cpu_median": float(np.median(c)), "cpu_p99": float(np.percentile(c, 99)),
            "wall_median": float(np.median(w)), "wall_p99": float(np.percentile(w, 99)),
            "frames": len(frames)}


def run_once(args, record: str) -> dict:
    keeper = FrameKeeper()
    seen = {}

    def on_loop(loop) -> None:
        loop.perceive = keeper
        seen["loop"] = loop

    cfg = config_from_dict(config(args, record))
    t0 = time.perf_counter()
    result = run_command.run_config(cfg, log=lambda line: print("  " + line, flush=True),
                                    on_loop=on_loop)
    wall = time.perf_counter() - t0
    s = result.summary
    print(format_summary(s))
    alone = perception_alone(keeper.extract, keeper.frames) if keeper.frames else None
    loop = seen.get("loop")
    can = loop.drive.stats if loop is not None and hasattr(loop.drive, "stats") else None
    return {"summary": s, "alone": alone, "wall_s": wall, "result": result, "can": can}


def report(args, out: dict, label: str) -> None:
    s, alone = out["summary"], out["alone"]
    c, j, floor = s["cpu_ms"], s["jitter_ms"], s["floor_ms"]
    print(f"--- {label}")
    if floor:
        limit = floor["p99"] + JITTER_MARGIN_MS
        print(f"period jitter p99 {j['p99']:.3f} ms against the floor's p99 {floor['p99']:.3f} "
              f"ms + {JITTER_MARGIN_MS:g} ms = {limit:.3f} ms: "
              f"{'MET' if j['p99'] <= limit else 'NOT MET'} (max {j['max']:.3f} ms)")
    print(f"compute per cycle, loop thread CPU time (no rendering): median {c['median']:.3f} / "
          f"p99 {c['p99']:.3f} ms (target p99 <= {COMPUTE_P99_MS:g} ms): "
          f"{'MET' if c['p99'] <= COMPUTE_P99_MS else 'NOT MET'}")
    w = s["compute_excl_capture_ms"]
    print(f"compute per cycle, wall time: median {w['median']:.3f} / p99 {w['p99']:.3f} ms")
    pc, pw = s["cpu_sections_ms"]["perceive"], s["sections_ms"]["perceive"]
    if alone:
        print(f"perception per frame in the loop: CPU median {pc['median']:.3f} / p99 "
              f"{pc['p99']:.3f} ms, wall median {pw['median']:.3f} / p99 {pw['p99']:.3f} ms")
        print(f"perception alone ({alone['frames']} frames of the run, same process): CPU "
              f"median {alone['cpu_median']:.3f} / p99 {alone['cpu_p99']:.3f} ms, wall median "
              f"{alone['wall_median']:.3f} / p99 {alone['wall_p99']:.3f} ms")
        print(f"loop / alone, median: CPU {pc['median'] / alone['cpu_median']:.2f}x, wall "
              f"{pw['median'] / alone['wall_median']:.2f}x")
    print(f"overruns {s['overruns']} in {s['cycles']} cycles; {out['wall_s']:.1f} s wall; "
          f"stopped by {out['result'].stopped_by}; recorder drops "
          f"{s['queue_drops'].get('recorder', 0)}")
    can = out["can"]
    if can:
        print(f"CAN drive: rx {can.get('rx_frames', 0)} frames, tx {can.get('tx_frames', 0)}, "
              f"faults {can.get('faults', 0)}, rx errors {can.get('rx_errors', 0)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of loop time")
    ap.add_argument("--in-process", action="store_true",
                    help="the simulator in the loop's process (rendering in a child)")
    ap.add_argument("--drive", choices=["can", "pybullet"], default="can",
                    help="pybullet = joints set directly (needs --in-process)")
    ap.add_argument("--capture", choices=["thread", "triggered"], default=None,
                    help="capture mode (default: thread with the world in its own process, "
                         "as with a real camera; triggered in-process)")
    ap.add_argument("--switch-interval-ms", type=float, default=None,
                    help="CPython's GIL switch interval during the run "
                         f"(default {run_command.GIL_SWITCH_INTERVAL_S * 1e3:g} ms)")
    ap.add_argument("--floor", type=float, default=5.0,
                    help="seconds of an empty 30 Hz loop before each run: the floor")
    ap.add_argument("--record", default=None, help="MCAP file (default: a temporary file)")
    ap.add_argument("--no-record", action="store_true", help="run without the recorder")
    ap.add_argument("--compare-recording", action="store_true",
                    help="run twice, without and with recording, and compare")
    ap.add_argument("--no-pace", action="store_true",
                    help="let the recorder and CAN receive threads run while the loop computes "
                         "([loop] pace_helpers = false)")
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
    where = ("IN-PROCESS (world, CAN nodes and stepping in the loop's process; rendering in a "
             "render child)" if args.in_process else
             "ROBOT-LIKE (world, CAN nodes and camera in their own process; CanDrive on the "
             "python-can remote hub)")
    print(f"bench_loop: {where}", flush=True)
    print(f"  wall clock 30 Hz for {args.duration:g} s, pybullet camera 320x240 ({args.capture} "
          f"capture), drive {args.drive}, GIL switch interval "
          f"{run_command.GIL_SWITCH_INTERVAL_S * 1e3:g} ms; {os.cpu_count()} CPUs, load "
          f"average {', '.join(f'{x:.2f}' for x in os.getloadavg())} (other processes share "
          f"them: the floor says how much)", flush=True)
    record = args.record or os.path.join(tmp.name, "bench.mcap")
    runs = ([("without recording", ""), ("with recording", record)] if args.compare_recording
            else [("without recording" if args.no_record else "with recording",
                   "" if args.no_record else record)])
    outs = {}
    for label, path in runs:
        print(f"=== {label}", flush=True)
        outs[label] = run_once(args, path)
        report(args, outs[label], label)
    if args.compare_recording:
        a, b = (outs[k]["summary"]["cpu_ms"] for k in ("without recording", "with recording"))
        ratio = b["median"] / a["median"]
        print(f"recording everything: compute per cycle (thread CPU) median {a['median']:.3f} "
              f"-> {b['median']:.3f} ms ({ratio:.2f}x), p99 {a['p99']:.3f} -> {b['p99']:.3f} ms "
              f"(target <= {RECORDING_OVERHEAD:.2f}x): "
              f"{'MET' if ratio <= RECORDING_OVERHEAD else 'NOT MET'}")
    print(f"pybullet imported in the loop's process: {'pybullet' in sys.modules}")
    for note in next(iter(outs.values()))["result"].notes or ["real-time priority / pinning: "
                                                              "not requested"]:
        print(f"scheduling: {note}")


if __name__ == "__main__":
    main()
