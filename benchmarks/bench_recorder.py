"""Recorder benchmark at the rate the control loop records everything (``robot.record``).

One loop cycle at 30 Hz, handed over by the loop's own ``LoopRecorder``: the features of the
frame, every third frame a 320x240 JPEG and its overlay, every third cycle a decision (action,
estimator state, discrete codes), the drive command and state, the safety state, the ground
truth, the timing, and 36 CAN frames (8 set-points out, encoder estimates and heartbeats in:
about 1,000 frames a second, as ``configs/sim-can.toml`` records): ~46 messages a cycle,
~1,400 a second.

Prints:
    * the loop's hand-off time per cycle, in real time (target p99 < 0.3 ms, a tenth of the
      loop's compute budget);
    * writer throughput as a multiple of real time (data fed as fast as possible; >= 3x), and
      that nothing is dropped at that rate with the default queues;
    * bytes per second on disk;
    * data lost when the recording process is SIGKILLed at a random moment (3 runs);
    * perception beside the writer: a 30 Hz thread perceiving 320x240 frames and handing
      over each cycle, without a recorder, with one, and with one paced by the loop's sleep
      (``robot.timing.IdleWindow``): per-frame perception in thread CPU and wall time.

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
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from logs.reader import read_messages  # noqa: E402
from logs.recorder import Recorder  # noqa: E402
from logs.recover import recover  # noqa: E402

PERIOD_NS = 33_333_333  # the loop at 30 Hz
CAN_PER_CYCLE = 36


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


class Cycle:
    """Hands one loop cycle to a recorder through ``robot.record.LoopRecorder``."""

    def __init__(self, rec) -> None:
        import can

        from hal.types import DriveCommand, DriveState, WheelState
        from robot.record import CanFrameTap, LoopRecorder

        self.now = 0
        self.tap = CanFrameTap(lambda: self.now)
        self.log = LoopRecorder(rec, 3, truth=lambda: {"learner": (0.1, 0.2, 0.3),
                                                        "keeper": (2.0, 0.0, 3.1),
                                                        "ball": (1.0, 0.5)}, can_tap=self.tap)
        self.frames = [can.Message(arbitration_id=(j % 8) << 5 | 0x09, data=bytes(range(8)),
                                   is_extended_id=False) for j in range(CAN_PER_CYCLE)]
        self.command = DriveCommand.from_arrays(np.full(4, 0.3), np.full(4, 0.1))
        self.state = DriveState(tuple(WheelState(0.3, 0.1, 0, 0, ()) for _ in range(4)), 0, (),
                                True)
        self.safety = SimpleNamespace(armed=True, estop_latched=False)
        x = {"x": np.arange(4.0), "lost": 0, "age_steps": 0, "age_s": 0.0}
        self.info = {"module": "shoot+avoid", "decided": True, "previous_action": 1,
                     "q_values": np.linspace(0, 1, 7), "q_shoot": np.zeros(7),
                     "q_avoid": np.zeros(7), "states": {"ball": x, "goal": x, "keeper": x},
                     "codes": {"ball": 3, "goal": 1, "keeper": 0, "shoot": 7, "combined": 7,
                               "hold_key": 7}}

    def features(self):
        return SimpleNamespace(ball=np.array([0.01, 0.1, 0.2, 0.05]), goal=np.full(11, 0.1),
                               robot=np.full(5, 0.02), ball_visible=True, goal_visible=True,
                               robot_visible=True)

    def can_traffic(self, t: int) -> None:
        """The cycle's CAN frames reach the tap (the drive does this, not the loop)."""
        self.now = t
        for j, frame in enumerate(self.frames):
            self.tap.record(frame, rx=j >= 8)

    def __call__(self, k: int, t: int, image: np.ndarray, features=None) -> None:
        """The loop's hand-off of one cycle (``can_traffic`` first)."""
        from hal.types import Frame

        self.log.frame(Frame(image, t, k), features or self.features(), k, 0)
        if k % 3 == 0:
            self.log.decision(t, k, 0, k, k % 7, self.info)
        self.log.cycle(t, k, self.command, self.state, self.safety, (), [], 0)
        self.log.rec.write("/loop/timing", {"cycle": k, "period_s": 1 / 30, "total_s": 0.002,
                                            "overrun": False}, t)


def _paced(seconds: float, step, window=None) -> None:
    """Call ``step(k, t)`` every 30 Hz cycle on absolute deadlines for ``seconds``."""
    start = time.monotonic_ns()
    k = 0
    while time.monotonic_ns() - start < seconds * 1e9:
        due = start + k * PERIOD_NS
        if window is not None:
            window.open(due)
        delay = (due - time.monotonic_ns()) / 1e9
        if delay > 0:
            time.sleep(delay)
        if window is not None:
            window.close()
        step(k, time.monotonic_ns())
        k += 1
    if window is not None:
        window.release()


def bench_handoff(seconds: float, images) -> None:
    from robot.timing import IdleWindow

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "handoff.mcap"
        times: list[int] = []
        cpu: list[int] = []
        window = IdleWindow()  # paced like the loop paces it on the wall clock
        with Recorder(path) as rec:
            rec.pace_with(window)
            cycle = Cycle(rec)

            def step(k: int, t: int) -> None:
                cycle.can_traffic(t)
                t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                cycle(k, t, images[k % len(images)])
                times.append(time.perf_counter_ns() - t0)
                cpu.append(time.thread_time_ns() - c0)

            _paced(seconds, step, window)
        stats = rec.stats
        size = path.stat().st_size
    t, c = np.array(times) / 1e6, np.array(cpu) / 1e6
    print(f"hand-off per cycle, real time {seconds:.0f} s ({len(t)} cycles, "
          f"{stats.handed / seconds:.0f} messages/s): thread CPU p50 {np.percentile(c, 50):.3f} "
          f"/ p99 {np.percentile(c, 99):.3f} ms, wall p50 {np.percentile(t, 50):.3f} / p99 "
          f"{np.percentile(t, 99):.3f} / max {t.max():.3f} ms (target p99 < 0.3 ms: a tenth "
          "of the loop's 3 ms compute budget)")
    print(f"  dropped {stats.dropped}, written {stats.written}; on disk "
          f"{size / seconds / 1024:.0f} KiB/s ({size / 1024 / 1024:.2f} MiB in {seconds:.0f} s)")


def bench_throughput(seconds: float, images) -> None:
    cycles = int(seconds * 1e9 / PERIOD_NS)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "throughput.mcap"
        rec = Recorder(path)  # the default queues: what the loop runs with
        cycle = Cycle(rec)
        t0 = time.perf_counter()
        for k in range(cycles):
            cycle.can_traffic(1_000_000_000 + k * PERIOD_NS)
            cycle(k, 1_000_000_000 + k * PERIOD_NS, images[k % len(images)])
            if k % 30 == 29:  # one second of data handed at once, then the writer catches up
                while rec.stats.handed - rec.stats.written > 2000:
                    time.sleep(0.001)
        stats = rec.finish()
        wall = time.perf_counter() - t0
        size = path.stat().st_size
        n = sum(1 for _ in read_messages(path, raw=True))
    print(f"writer throughput: {seconds:.0f} s of data in {wall:.2f} s = {seconds / wall:.1f}x "
          f"real time (target >= 3x); {stats.written} messages, {stats.chunks} chunks; "
          f"dropped {stats.dropped}, rejected {stats.rejected} (target 0), read back {n}")
    print(f"bytes on disk: {size / seconds / 1024:.0f} KiB/s of recording "
          f"({size / stats.written:.0f} B/message on average)")


def child(path: str) -> None:
    images = camera_images()
    rec = Recorder(path)
    cycle = Cycle(rec)
    print(f"ready {time.monotonic_ns()}", flush=True)
    def step(k: int, t: int) -> None:
        cycle.can_traffic(t)
        cycle(k, t, images[k % len(images)])

    _paced(3600.0, step)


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
                  f"{lost:.2f} s")
    print(f"data lost in a SIGKILL: mean {np.mean(losses):.2f} s, max {np.max(losses):.2f} s "
          "(chunks close every 0.8 s or 512 KiB)")


def bench_beside_perception(seconds: float, images) -> None:
    import cv2

    from perception import extract_features
    from robot.timing import IdleWindow

    cv2.setNumThreads(1)  # as the loop runs it (LoopConfig.perception_threads)
    rows = {}
    for label in ("no recorder", "recorder", "recorder paced by the loop's sleep"):
        with tempfile.TemporaryDirectory() as d:
            rec = None if label == "no recorder" else Recorder(Path(d) / "p.mcap")
            window = IdleWindow() if "paced" in label else None
            if rec is not None and window is not None:
                rec.pace_with(window)
            cycle = Cycle(rec) if rec is not None else None
            cpu, wall = [], []

            def step(k: int, t: int, cycle=cycle, cpu=cpu, wall=wall) -> None:
                image = images[k % len(images)]
                t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
                feats = extract_features(image)
                wall.append(time.perf_counter_ns() - t0)
                cpu.append(time.thread_time_ns() - c0)
                if cycle is not None:
                    cycle.can_traffic(t)
                    cycle(k, t, image, feats)

            _paced(seconds, step, window)
            dropped = rec.finish().dropped if rec is not None else 0
        c, w = np.array(cpu[5:]) / 1e6, np.array(wall[5:]) / 1e6
        rows[label] = (np.median(c), np.percentile(c, 99), np.median(w), np.percentile(w, 99))
        base = rows["no recorder"]
        print(f"  perception per frame, {label:<36}: CPU median {rows[label][0]:.3f} "
              f"({rows[label][0] / base[0]:.2f}x) / p99 {rows[label][1]:.3f} ms, wall median "
              f"{rows[label][2]:.3f} ({rows[label][2] / base[2]:.2f}x) / p99 "
              f"{rows[label][3]:.3f} ms; dropped {dropped}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    images = camera_images()
    print(f"load: the loop recording everything at 30 Hz (320x240 JPEG every third frame, "
          f"{CAN_PER_CYCLE} CAN frames a cycle); cpus={os.cpu_count()}, load avg "
          f"{os.getloadavg()[0]:.1f} (figures are noisy on a shared machine)")
    bench_handoff(args.seconds, images)
    bench_throughput(args.seconds * 2, images)
    bench_sigkill()
    print("perception beside the writer (30 Hz, 320x240, one OpenCV thread):")
    bench_beside_perception(max(args.seconds, 5.0), images)


if __name__ == "__main__":
    main()
