"""The loop's figures: CPU time per section without the renderer in lock-step (no jitter),
the jitter beside the machine's floor on the wall clock; the idle window that paces the
loop's helper threads."""

from __future__ import annotations

import threading
import time

from hal.fake import FakeCamera, FakeDrive
from robot import safety as S
from robot.loop import ControlLoop, LoopConfig
from robot.rule_controllers import ConstantController
from robot.timing import IdleWindow, ManualClock, WallClock, format_summary, measure_floor


def _loop(clock, **cfg):
    camera, drive = FakeCamera(clock=clock.now_ns), FakeDrive()
    camera.configure()
    drive.configure()
    return ControlLoop(drive, camera, ConstantController(1), clock, LoopConfig(**cfg),
                       S.SafetyMonitor(S.SafetyConfig(auto_arm=True)))


def test_lockstep_figures_are_cpu_time_without_the_renderer_and_no_jitter():
    loop = _loop(ManualClock())
    loop.run(max_cycles=20)
    s = loop.summary()
    text = format_summary(s)
    assert s["lockstep"] and s["cpu_ms"]["median"] > 0
    assert "loop thread CPU time without the renderer" in text
    assert "renderer" in text and "inline capture: not counted" in text
    assert "period jitter: none to show" in text and "floor" not in text
    # CPU time of a cycle never exceeds its wall time (same sections, same thread).
    assert s["cpu_ms"]["median"] <= s["compute_ms"]["median"] + 1e-3


def test_wall_clock_figures_put_the_jitter_beside_the_floor():
    loop = _loop(WallClock(), rate_hz=100.0, decision_period_s=0.01)
    loop.stats.floor = measure_floor(100.0, 0.2)
    try:
        loop.run(max_cycles=20)
    finally:
        loop.shutdown()  # stops its capture thread
    text = format_summary(loop.summary())
    assert "period jitter: median" in text
    assert "floor (an empty loop at 100 Hz" in text and "loop p99 - floor p99 =" in text
    assert loop.idle.left() == float("inf")  # released after the run


def test_idle_window_opens_for_the_sleep_and_waits_without_spinning():
    w = IdleWindow(margin_s=0.002)
    assert w.left() == float("inf") and not w.overdue(0.0)  # released: never wait
    w.close()
    assert w.left() == 0.0
    time.sleep(0.012)
    assert w.overdue(0.01)  # a long cycle: helpers stop waiting for it
    opened = []

    def helper():
        opened.append(w.wait(1.0, 0.005))

    t = threading.Thread(target=helper)
    t.start()
    time.sleep(0.05)
    assert not opened  # blocked while the loop computes
    w.open(time.monotonic_ns() + 30_000_000)
    t.join(1.0)
    assert opened and 0.02 < opened[0] <= 0.028  # the sleep minus the margin
    w.close()
    assert w.wait(0.01) == 0.0  # timed out: still closed
