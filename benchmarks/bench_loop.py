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
  the run on frames of the run (thread CPU and wall time), back to back and paced at the
  loop's rate: the paced figure is the fair one (a sleep between frames leaves caches and
  clocks cold, which costs perception 1.3-2.5x here by itself); the rest is what the loop's
  other threads (capture, recorder, CAN receive) cost it;
* ``--compare-recording``: the whole run twice, without and with recording, and what the
  recording adds to the compute per cycle (target <= 10 %). Wall-clock runs do not repeat
  and perception's cost follows what the camera sees (a visible ball costs 3x an empty
  field), so the compare takes perception out: the rest of the cycle directly, perception by
  its ratio to perception alone in its own run.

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

from robot import assemble as assembly  # noqa: E402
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
                 "pace_helpers": not args.no_pace,
                 "perception_threads": args.perception_threads},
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


def perception_alone(extract, frames: list[np.ndarray], period_s: float,
                     repeats: int = 3) -> dict:
    """Per-frame perception, ms (median / p99 in thread CPU and wall time), nothing else of
    ours running: back to back (what ``bench_perception`` measures: warm caches), and paced
    at the loop's rate (a sleep between frames, as in the loop: caches and clocks go cold)."""
    for f in frames[:5]:
        extract(f)
    out = {"frames": len(frames)}
    for mode in ("back_to_back", "paced"):
        cpu, wall = [], []
        for _ in range(repeats):
            for f in frames:
                if mode == "paced":
                    time.sleep(period_s)
                t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                extract(f)
                wall.append(time.perf_counter_ns() - t0)
                cpu.append(time.thread_time_ns() - c0)
        c, w = np.array(cpu) / 1e6, np.array(wall) / 1e6
        out[mode] = {"cpu_median": float(np.median(c)), "cpu_p99": float(np.percentile(c, 99)),
                     "wall_median": float(np.median(w)),
                     "wall_p99": float(np.percentile(w, 99))}
    return out


def run_once(args, record: str) -> dict:
    keeper = FrameKeeper()
    seen = {}

    def on_loop(loop) -> None:
        loop.perceive = keeper
        seen["loop"] = loop

    cfg = config_from_dict(config(args, record))
    t0 = time.perf_counter()
    result = assembly.run_config(cfg, log=lambda line: print("  " + line, flush=True),
                                    on_loop=on_loop)
    wall = time.perf_counter() - t0
    s = result.summary
    print(format_summary(s))
    alone = (perception_alone(keeper.extract, keeper.frames, 1 / 30) if keeper.frames
             else None)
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
        for mode, what in (("back_to_back", "back to back"), ("paced", "paced at 30 Hz")):
            a = alone[mode]
            print(f"perception alone, {what} ({alone['frames']} frames of the run, same "
                  f"process): CPU median {a['cpu_median']:.3f} / p99 {a['cpu_p99']:.3f} ms, "
                  f"wall median {a['wall_median']:.3f} / p99 {a['wall_p99']:.3f} ms; loop / "
                  f"alone: CPU {pc['median'] / a['cpu_median']:.2f}x, wall "
                  f"{pw['median'] / a['wall_median']:.2f}x")
    print(f"overruns {s['overruns']} in {s['cycles']} cycles; {out['wall_s']:.1f} s wall; "
          f"stopped by {out['result'].stopped_by}; recorder drops "
          f"{s['queue_drops'].get('recorder', 0)}")
    can = out["can"]
    if can:
        print(f"CAN drive: rx {can.get('rx_frames', 0)} frames, tx {can.get('tx_frames', 0)}, "
              f"faults {can.get('faults', 0)}, rx errors {can.get('rx_errors', 0)}")


def _split(out: dict) -> tuple[float, float, float]:
    """Per cycle, ms of thread CPU time: (all, perception, the rest) as means."""
    s = out["summary"]
    total = s["cpu_ms"]["mean"]
    p = s["cpu_sections_ms"]["perceive"]
    perception = p["mean"] * p["n"] / max(1, s["cycles"]) if p["n"] else 0.0
    return total, perception, total - perception


def compare(without: dict, with_: dict) -> None:
    """What recording costs the loop, from two runs whose scenes differ (wall-clock runs do
    not repeat: perception's cost follows what the camera sees). So perception is taken out:
    the rest of the cycle is compared directly, perception by its ratio to perception alone
    at the same pace in its own run."""
    (a_all, a_p, a_rest), (_, _, b_rest) = _split(without), _split(with_)
    ratio = {k: out["summary"]["cpu_sections_ms"]["perceive"]["median"]
             / out["alone"]["paced"]["cpu_median"]
             for k, out in (("without", without), ("with", with_)) if out["alone"]}
    extra_rest = b_rest - a_rest
    extra_perception = a_p * (ratio["with"] / ratio["without"] - 1) if len(ratio) == 2 else 0.0
    share = (extra_rest + extra_perception) / a_all if a_all else float("nan")
    print(f"recording everything, per cycle in thread CPU time: the loop without perception "
          f"{a_rest:.4f} -> {b_rest:.4f} ms ({extra_rest:+.4f}); perception in the loop / alone "
          f"{ratio.get('without', float('nan')):.2f}x -> {ratio.get('with', float('nan')):.2f}x "
          f"({extra_perception:+.3f} ms); together {100 * share:+.1f} % of the loop's "
          f"{a_all:.3f} ms (target <= +{100 * (RECORDING_OVERHEAD - 1):.0f} %): "
          f"{'MET' if share <= RECORDING_OVERHEAD - 1 else 'NOT MET'}")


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
                         f"(default {assembly.GIL_SWITCH_INTERVAL_S * 1e3:g} ms)")
    ap.add_argument("--floor", type=float, default=5.0,
                    help="seconds of an empty 30 Hz loop before each run: the floor")
    ap.add_argument("--record", default=None, help="MCAP file (default: a temporary file)")
    ap.add_argument("--no-record", action="store_true", help="run without the recorder")
    ap.add_argument("--compare-recording", action="store_true",
                    help="run twice, without and with recording, and compare")
    ap.add_argument("--no-pace", action="store_true",
                    help="let the recorder and CAN receive threads run while the loop computes "
                         "([loop] pace_helpers = false)")
    ap.add_argument("--perception-threads", type=int, default=1,
                    help="OpenCV threads ([loop] perception_threads; 0 = OpenCV's default)")
    ap.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority (0 = off)")
    ap.add_argument("--cpu", type=int, default=-1, help="pin the loop thread (-1 = off)")
    args = ap.parse_args()
    if args.drive == "pybullet" and not args.in_process:
        ap.error("--drive pybullet sets the joints in this process: add --in-process")
    if args.capture is None:
        args.capture = "triggered" if args.in_process else "thread"
    if args.switch_interval_ms is not None:
        assembly.GIL_SWITCH_INTERVAL_S = args.switch_interval_ms / 1e3
    tmp = tempfile.TemporaryDirectory()
    where = ("IN-PROCESS (world, CAN nodes and stepping in the loop's process; rendering in a "
             "render child)" if args.in_process else
             "ROBOT-LIKE (world, CAN nodes and camera in their own process; CanDrive on the "
             "python-can remote hub)")
    print(f"bench_loop: {where}", flush=True)
    print(f"  wall clock 30 Hz for {args.duration:g} s, pybullet camera 320x240 ({args.capture} "
          f"capture), drive {args.drive}, GIL switch interval "
          f"{assembly.GIL_SWITCH_INTERVAL_S * 1e3:g} ms; {os.cpu_count()} CPUs, load "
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
        compare(outs["without recording"], outs["with recording"])
    print(f"pybullet imported in the loop's process: {'pybullet' in sys.modules}")
    for note in next(iter(outs.values()))["result"].notes or ["real-time priority / pinning: "
                                                              "not requested"]:
        print(f"scheduling: {note}")


if __name__ == "__main__":
    main()
