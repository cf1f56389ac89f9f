"""Shared fixtures of the logs tests: small recordings written by the real Recorder."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from logs.recorder import Recorder, RecorderConfig

#: a roomy queue so that no test recording drops anything
ROOMY = dict(queue_size=100_000, image_queue_size=10_000)


def field_image(h: int = 24, w: int = 32, k: int = 0) -> np.ndarray:
    """A small green image with an orange ball that moves with ``k``."""
    img = np.zeros((h, w, 3), np.uint8)
    img[...] = (26, 115, 31)
    x = 2 + (3 * k) % max(1, w - 8)
    img[h // 3: h // 3 + 6, x: x + 6] = (255, 102, 0)
    return img


def sample_messages(n: int = 20, t0: int = 1_000_000_000, dt: int = 33_000_000):
    """(kind, topic, value, stamp) tuples covering every channel, time-ordered."""
    out = []
    h, w = field_image().shape[:2]
    for i in range(n):
        t = t0 + i * dt
        out.append(("image", "/camera/image", field_image(k=i), t))
        out.append(("json", "/perception/features", {
            "ball": [0.1 * i, 0.5, 0.5, 0.02], "goal": [0.0] * 11, "robot": [0.3] * 5,
            "ball_visible": True, "goal_visible": False, "robot_visible": True}, t))
        out.append(("json", "/perception/overlay", {
            "width": w, "height": h, "ball": [0.01, 0.1 * (i % 5), 0.2, 0.05],
            "goal": [0.1, 0.0, -0.5, -0.4, -0.6, 0.4, -0.6, 0.4, -0.3, -0.4, -0.3],
            "robot": [0.02, 0.1, -0.4, 0.1, 0.2], "ball_visible": True, "goal_visible": True,
            "robot_visible": i % 2 == 0}, t))
        state = {"x": [1.0, -2.0], "lost": 0, "age_steps": 0, "age_s": 0.0}
        out.append(("json", "/estimator/state", {"step": i, "trial": 0, "frame_seq": i,
                                                 "keeper": state, "ball": state,
                                                 "goal": {**state, "lost": 2, "age_steps": 3,
                                                          "age_s": 0.3}}, t))
        out.append(("json", "/state/discrete", {"step": i, "ball": 3, "goal": 1, "keeper": 0,
                                                "shoot": 7, "combined": 7, "hold_key": 7}, t))
        out.append(("json", "/policy/action", {"action": i % 7, "v": 1, "phi": -1,
                                               "module": "shoot+avoid",
                                               "q_values": [0.1] * 7}, t))
        out.append(("json", "/safety/state", {"step": i, "armed": True, "estop": False,
                                              "moving": True, "stop_reasons": [],
                                              "last_stop_reason": "not_armed",
                                              "last_stop_step": 0}, t))
        out.append(("json", "/drive/command", {"modules": [
            {"speed_mps": 0.1 * j, "steer_rad": -0.1 * j} for j in range(4)]}, t))
        out.append(("json", "/drive/state", {"modules": [
            {"speed_mps": 0.1, "steer_rad": 0.0, "speed_stamp_ns": t, "steer_stamp_ns": t,
             "faults": []} for _ in range(4)], "stamp_ns": t, "faults": [], "active": True}, t))
        out.append(("json", "/loop/timing", {"cycle": i, "period_s": 0.033, "total_s": 0.01,
                                             "overrun": False, "sections_s": {"perceive": 0.004}},
                    t))
        out.append(("json", "/sim/ground_truth", {"learner": [0.0, 1.0, 0.5],
                                                  "keeper": [2.0, 0.0, 3.1], "ball": [1.0, 0.2]},
                    t))
        for k in range(3):
            out.append(("json", "/can/frames", {"arbitration_id": 0x100 + k, "data_hex": "0102ff",
                                                "is_extended_id": False, "dlc": 3},
                        t + k * 10_000_000))
        if i % 10 == 0:
            out.append(("json", "/trial/event", {"event": "start", "trial": i // 10}, t))
    out.sort(key=lambda m: m[3])
    return out


def record(path, messages, config: RecorderConfig | None = None, **kwargs) -> Recorder:
    """Record ``messages`` (from :func:`sample_messages`) to ``path`` and finish."""
    cfg = config or RecorderConfig(**ROOMY)
    with Recorder(path, cfg, **kwargs) as rec:
        for kind, topic, value, stamp in messages:
            if kind == "image":
                rec.write_image(topic, value, stamp, seq=stamp // 1000)
            else:
                rec.write(topic, value, stamp)
    assert rec.error is None and rec.stats.dropped == 0 and rec.stats.rejected == 0
    return rec


@pytest.fixture(scope="module")
def sample_file(tmp_path_factory):
    """A small recording of every channel (read-only: tests must not modify it)."""
    path = tmp_path_factory.mktemp("sample") / "sample.mcap"
    record(path, sample_messages(), RecorderConfig(chunk_bytes=4096, **ROOMY),
           run_config={"camera": {"backend": "fake"}}, seed=7)
    return path


@pytest.fixture(autouse=True)
def no_leaked_recorder_threads():
    """Fail a test that leaves a recorder writer thread running (only threads that test
    started: one leak must not fail every later test too)."""
    before = set(threading.enumerate())
    yield
    alive = [t for t in threading.enumerate()
             if t.name == "logs-recorder" and t.is_alive() and t not in before]
    for t in alive:
        t.join(5.0)
    assert not [t for t in alive if t.is_alive()], "a Recorder was not finished"
