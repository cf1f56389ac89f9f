"""A recording process for the crash, signal and full-disk tests (run as a script).

    python -m tests.logs.recording_child MODE PATH

MODE ``crash``: record at the default rates (30 fps 320x240 + 100 Hz CAN + the other
channels) in real time until killed. ``sigterm``: the same with ``handle_signals=True``.
``fsize``: set RLIMIT_FSIZE to 300 kB (SIGXFSZ ignored), record as fast as possible, then
print a JSON report and exit 0.
"""

from __future__ import annotations

import json
import resource
import signal
import sys
import time

import numpy as np

from logs.recorder import Recorder, RecorderConfig


def camera_image(k: int, rng: np.random.Generator) -> np.ndarray:
    img = np.empty((240, 320, 3), np.uint8)
    img[...] = (26, 115, 31)
    img[:60] = (235, 235, 235)
    x = 40 + (4 * k) % 220
    img[130:150, x:x + 20] = (255, 102, 0)
    img += rng.integers(0, 12, size=img.shape, dtype=np.uint8)  # sensor noise: real JPEG sizes
    return img


def record_tick(rec: Recorder, k: int, t: int, img: np.ndarray | None) -> None:
    rec.write("/can/frames", {"arbitration_id": 0x200 + k % 8, "data_hex": "00112233",
                              "dlc": 4}, t)
    if img is None:
        return
    rec.write_image("/camera/image", img, t, seq=k)
    rec.write("/perception/features", {"ball": [0.1, 0.5, 0.5, 0.02], "goal": [0.0] * 11,
                                       "robot": [0.0] * 5, "ball_visible": True}, t)
    rec.write("/estimator/state", {"keeper": {"x": [0.1, 0.2, 0.3, 0.4], "lost": 0,
                                              "age_steps": 0}}, t)
    rec.write("/policy/action", {"action": k % 7}, t)
    rec.write("/drive/command", {"modules": [{"speed_mps": 0.2, "steer_rad": 0.1}] * 4}, t)
    rec.write("/drive/state", {"modules": [{"speed_mps": 0.2, "steer_rad": 0.1}] * 4,
                               "stamp_ns": t, "active": True}, t)
    rec.write("/loop/timing", {"cycle": k, "total_s": 0.004}, t)
    rec.write("/sim/ground_truth", {"learner": [0, 0, 0], "keeper": [1, 1, 0], "ball": [2, 0]}, t)


def realtime(rec: Recorder) -> None:
    rng = np.random.default_rng(0)
    images = [camera_image(k, rng) for k in range(8)]
    t0 = time.monotonic_ns()
    print(f"ready {t0}", flush=True)
    k = 0
    while True:  # 100 Hz ticks; every third carries a frame (33.3 fps)
        due = t0 + k * 10_000_000
        delay = (due - time.monotonic_ns()) / 1e9
        if delay > 0:
            time.sleep(delay)
        record_tick(rec, k, time.monotonic_ns(), images[k % 8] if k % 3 == 0 else None)
        k += 1


def fill_disk(path: str) -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    rec = Recorder(path, RecorderConfig(chunk_bytes=64 * 1024))
    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))
    rng = np.random.default_rng(1)
    images = [camera_image(k, rng) for k in range(4)]
    loops = 0
    for k in range(600):
        record_tick(rec, k, 1_000_000_000 + k * 10_000_000, images[k % 4] if k % 3 == 0 else None)
        loops += 1
        time.sleep(0.001)
    accepted_after = rec.write("/trial/event", {"event": "end"}, 9_000_000_000)
    stats = rec.finish()
    print(json.dumps({"error": str(rec.error) if rec.error else None,
                      "error_type": type(rec.error).__name__, "accepted_after": accepted_after,
                      "loops": loops, "lost": stats.lost, "written": stats.written}))


def main(mode: str, path: str) -> None:
    if mode == "crash":
        realtime(Recorder(path))
    elif mode == "sigterm":
        realtime(Recorder(path, handle_signals=True))
    elif mode == "fsize":
        fill_disk(path)
    else:
        raise SystemExit(f"unknown mode {mode!r}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
