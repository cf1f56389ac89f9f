"""Recorder benchmark: 30 fps 320x240 JPEG + 100 Hz CAN + every other channel at 30 Hz.

Prints:
    * hand-off time of ``write``/``write_image`` on the loop's thread, in real time (target
      p99 < 0.2 ms);
    * writer throughput as a multiple of real time (data fed as fast as possible; >= 3x);
    * bytes per second on disk;
    * data lost when the recording process is SIGKILLed at a random moment (3 runs).

    python benchmarks/bench_recorder.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from logs.reader import read_messages  # noqa: E402
from logs.recorder import Recorder, RecorderConfig  # noqa: E402
from logs.recover import recover  # noqa: E402

TICK_NS = 10_000_000  # 100 Hz CAN; every third tick carries a camera frame and the rest


def camera_images(n: int = 120) -> list[np.ndarray]:
    """Distinct field-like 320x240 frames with sensor noise (no repeats inside a chunk)."""
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        img = np.empty((240, 320, 3), np.uint8)
        img[...] = (26, 115, 31)
        img[:60] = (235, 235, 235)
        x = 40 + (2 * k) % 260
        img[130:150, x:x + 20] = (255, 102, 0)
        img += rng.integers(0, 12, size=img.shape, dtype=np.uint8)
        out.append(img)
    return out


def tick(rec: Recorder, k: int, t: int, images: list[np.ndarray], times: list[int] | None):
    """One 10 ms tick of the robot loop's recording; appends hand-off durations to times."""
    pc = time.perf_counter_ns
    calls = [("/can/frames", {"arbitration_id": 0x200 + k % 8, "data_hex": "0011223344556677",
                              "dlc": 8, "is_rx": True})]
    if k % 3 == 0:
        calls += [
            ("/perception/features", {"ball": [0.01, 0.1, 0.2, 0.05], "goal": [0.1] * 11,
                                      "robot": [0.02] * 5, "ball_visible": True,
                                      "goal_visible": True, "robot_visible": True}),
            ("/estimator/state", {"keeper": [0.1, 0.2, 0.3, 0.4], "ball": [0.5] * 4,
                                  "goal": [0.1, 0.2], "discrete": [0, 1, 2, 1]}),
            ("/policy/action", {"action": k % 7, "v": 1, "phi": 0}),
            ("/drive/command", {"modules": [{"speed_mps": 0.2, "steer_rad": 0.1}] * 4}),
            ("/drive/state", {"modules": [{"speed_mps": 0.2, "steer_rad": 0.1,
                                           "speed_stamp_ns": t, "steer_stamp_ns": t,
                                           "faults": []}] * 4, "stamp_ns": t, "faults": [],
                              "active": True}),
            ("/loop/timing", {"cycle": k, "period_s": 0.0333, "total_s": 0.004,
                              "overrun": False, "sections_s": {"read": 0.001, "act": 0.002}}),
            ("/sim/ground_truth", {"learner": [0.0, 0.1, 0.2], "keeper": [2.0, 0.0, 3.1],
                                   "ball": [1.0, 0.5]}),
        ]
        t0 = pc()
        rec.write_image("/camera/image", images[(k // 3) % len(images)], t, seq=k // 3)
        if times is not None:
            times.append(pc() - t0)
    for topic, msg in calls:
        t0 = pc()
        rec.write(topic, msg, t)
        if times is not None:
            times.append(pc() - t0)


def bench_handoff(seconds: float, images) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "handoff.mcap"
        times: list[int] = []
        with Recorder(path) as rec:
            start = time.monotonic_ns()
            k = 0
            while time.monotonic_ns() - start < seconds * 1e9:
                due = start + k * TICK_NS
                delay = (due - time.monotonic_ns()) / 1e9
                if delay > 0:
                    time.sleep(delay)
                tick(rec, k, time.monotonic_ns(), images, times)
                k += 1
        stats = rec.stats
        size = path.stat().st_size
    t = np.array(times) / 1e6
    print(f"hand-off, real time {seconds:.0f} s ({len(t)} calls): p50 {np.percentile(t, 50):.4f} "
          f"ms, p99 {np.percentile(t, 99):.4f} ms, max {t.max():.3f} ms (target p99 < 0.2 ms)")
    print(f"  dropped {stats.dropped}, written {stats.written}; on disk "
          f"{size / seconds / 1024:.0f} KiB/s ({size / 1024 / 1024:.2f} MiB in {seconds:.0f} s)")


def bench_throughput(seconds: float, images) -> None:
    ticks = int(seconds * 1e9 / TICK_NS)
    cfg = RecorderConfig(queue_size=ticks * 3 + 100, image_queue_size=ticks // 3 + 10)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "throughput.mcap"
        rec = Recorder(path, cfg)
        t0 = time.perf_counter()
        for k in range(ticks):
            tick(rec, k, 1_000_000_000 + k * TICK_NS, images, None)
        stats = rec.finish()
        wall = time.perf_counter() - t0
        size = path.stat().st_size
        n = sum(1 for _ in read_messages(path, raw=True))
    assert stats.dropped == 0 and n == stats.written, (stats, n)
    print(f"writer throughput: {seconds:.0f} s of data in {wall:.2f} s = {seconds / wall:.1f}x "
          f"real time (target >= 3x); {stats.written} messages, {stats.chunks} chunks")
    print(f"bytes on disk: {size / seconds / 1024:.0f} KiB/s of recording "
          f"({size / stats.written:.0f} B/message on average)")


def child(path: str) -> None:
    images = camera_images()
    rec = Recorder(path)
    start = time.monotonic_ns()
    print(f"ready {start}", flush=True)
    k = 0
    while True:
        due = start + k * TICK_NS
        delay = (due - time.monotonic_ns()) / 1e9
        if delay > 0:
            time.sleep(delay)
        tick(rec, k, time.monotonic_ns(), images, None)
        k += 1


def bench_sigkill(runs: int = 3) -> None:
    losses = []
    for run in range(runs):
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "killed.mcap"
            proc = subprocess.Popen([sys.executable, __file__, "--child", str(path)],
                                    stdout=subprocess.PIPE, text=True)
            start = int(proc.stdout.readline().split()[1])
            time.sleep(random.Random(run).uniform(1.0, 3.0))
            kill_ns = time.monotonic_ns()
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            report = recover(path, Path(d) / "fixed.mcap")
            stamps = [m.stamp_ns for m in read_messages(Path(d) / "fixed.mcap", raw=True)]
            lost = (kill_ns - max(stamps, default=start)) / 1e9
            losses.append(lost)
            print(f"  SIGKILL run {run}: killed after {(kill_ns - start) / 1e9:.2f} s, kept "
                  f"{report.messages} messages in {report.chunks} chunks, lost the last "
                  f"{lost:.2f} s (~{lost * 310:.0f} messages, {lost * 30:.0f} frames)")
    print(f"data lost in a SIGKILL: mean {np.mean(losses):.2f} s, max {np.max(losses):.2f} s "
          "(chunks close every 0.8 s or 512 KiB)")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    images = camera_images()
    print(f"load: 30 fps 320x240 JPEG + 100 Hz CAN + 7 channels at 30 Hz "
          f"(~{100 + 30 * 8} messages/s); cpus={os.cpu_count()}, load avg "
          f"{os.getloadavg()[0]:.1f} (figures are noisy on a shared machine)")
    bench_handoff(args.seconds, images)
    bench_throughput(args.seconds * 2, images)
    bench_sigkill()


if __name__ == "__main__":
    main()
