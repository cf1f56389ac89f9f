"""Each stop condition stops the motors within one cycle (simulated time, fake devices)."""

from __future__ import annotations

import numpy as np
import pytest

from hal.errors import DriveFaultError
from hal.fake import FakeCamera, FakeDrive
from robot import safety as S
from robot.loop import ControlLoop, LoopConfig
from robot.rule_controllers import FORWARD, ConstantController
from robot.timing import ManualClock

PERIOD = LoopConfig().period_ns
BALL_AHEAD = np.zeros(20)
BALL_AHEAD[0:4] = (0.05, 0.0, 0.2, 0.1)


class Features:
    """Settable output of the fake perception (a hand-written fake, not a mock)."""

    def __init__(self) -> None:
        self.vector = BALL_AHEAD.copy()
        self.calls = 0
        self.clock = None
        self.spend_ns = 0

    def __call__(self, image):
        self.calls += 1
        if self.spend_ns and self.clock is not None:
            self.clock.advance(self.spend_ns)
        return self.vector.copy()


class FakeLink:
    def __init__(self) -> None:
        self.hb_ns = None
        self.texts = []
        self.published = []

    def gcs_heartbeat_ns(self):
        return self.hb_ns

    def statustext(self, text, severity=6):
        self.texts.append((severity, text))

    def publish(self, status):
        self.published.append(status)


def make(link=None, **safety):
    clock = ManualClock(start_ns=10**9)
    drive = FakeDrive(clock=clock.now_ns)
    camera = FakeCamera(clock=clock.now_ns)
    drive.configure()
    camera.configure()
    feats = Features()
    feats.clock = clock
    cfg = S.SafetyConfig(auto_arm=True, **safety)
    loop = ControlLoop(drive, camera, ConstantController(FORWARD), clock, LoopConfig(),
                       S.SafetyMonitor(cfg), perceive=feats, link=link)
    return loop, clock, drive, camera, feats


def step(loop, clock, n=1):
    for _ in range(n):
        clock.advance(PERIOD)
        loop.cycle(clock.now_ns())


def moving(drive) -> bool:
    return bool(np.all(np.abs(drive.last_applied.speeds()) > 0.05))


def stopped(drive) -> bool:
    return bool(np.all(drive.last_applied.speeds() == 0.0))


def warm(loop, clock, drive):
    step(loop, clock, 10)
    assert moving(drive) and loop.last_reasons == ()


def test_loop_drives_the_held_action_between_decisions():
    loop, clock, drive, _, feats = make()
    step(loop, clock, 30)
    assert loop.stats.decisions == 10  # 30 Hz loop, 10 Hz policy
    assert drive.last_applied.speeds() == pytest.approx([0.5] * 4)
    assert drive.state == "active"


def test_camera_freeze_stops_within_one_cycle():
    loop, clock, drive, camera, _ = make()
    warm(loop, clock, drive)
    camera.freeze()
    frozen_at = clock.now_ns()
    while clock.now_ns() - frozen_at <= 200_000_000:
        assert moving(drive)
        step(loop, clock)
    # The first cycle whose newest frame is older than 200 ms has stopped the motors.
    assert stopped(drive) and S.FRAME_STALE in loop.last_reasons
    camera.freeze(False)
    step(loop, clock, 5)
    assert moving(drive)


def test_drive_fault_stops_within_one_cycle():
    loop, clock, drive, _, _ = make()
    warm(loop, clock, drive)
    drive.inject_fault("front_left_drive: node 0 lost (no heartbeat for 0.3 s)")
    step(loop, clock)
    assert stopped(drive) and S.DRIVE_FAULT in loop.last_reasons


class StopFailsDrive(FakeDrive):
    """A drive whose link broke: every send fails, stops included (bus-off on the robot)."""

    broken = False

    def _write(self, applied):
        if self.broken:
            raise DriveFaultError("bus-off: the CAN controller stopped sending")
        super()._write(applied)


def test_a_stop_that_fails_is_a_drive_fault_not_an_exception():
    loop, clock, _, _, _ = make()
    drive = StopFailsDrive(clock=clock.now_ns)
    drive.configure()
    loop.drive = drive
    warm(loop, clock, drive)
    drive.broken = True
    step(loop, clock, 3)   # writes fail, then every cycle's stop fails: the loop keeps going
    assert S.DRIVE_FAULT in loop.last_reasons
    assert loop.drive_errors >= 3 and "bus-off" in loop.last_drive_error


def test_nan_features_stop_within_one_cycle_and_skip_the_controller():
    loop, clock, drive, _, feats = make()
    warm(loop, clock, drive)
    decisions = loop.stats.decisions
    feats.vector[2] = np.nan
    step(loop, clock, 4)
    assert stopped(drive) and S.NONFINITE in loop.last_reasons
    assert loop.stats.decisions == decisions


def test_estop_stops_within_one_cycle_and_latches_until_local_reset():
    loop, clock, drive, _, _ = make()
    warm(loop, clock, drive)
    loop.safety.estop("forced disarm from the ground station")
    step(loop, clock)
    assert stopped(drive) and drive.state == "configured"
    assert loop.safety.arm()[0] is False
    step(loop, clock, 30)
    assert stopped(drive) and S.ESTOP in loop.last_reasons
    loop.safety.local_reset()
    step(loop, clock, 3)
    assert stopped(drive)  # still disarmed: the reset does not arm
    assert loop.safety.arm()[0]
    step(loop, clock, 6)
    assert moving(drive)


def test_lost_gcs_heartbeat_stops_within_one_cycle():
    link = FakeLink()
    loop, clock, drive, _, _ = make(link=link, require_gcs=True)
    link.hb_ns = clock.now_ns()
    warm(loop, clock, drive)
    last_hb = link.hb_ns
    while clock.now_ns() - last_hb <= 3_000_000_000:
        assert moving(drive)
        step(loop, clock)
    assert stopped(drive) and S.GCS_LOST in loop.last_reasons
    assert any("gcs_heartbeat_lost" in t for _, t in link.texts)
    link.hb_ns = clock.now_ns()
    step(loop, clock, 6)
    assert moving(drive)


def test_no_motion_before_the_first_gcs_heartbeat_when_required():
    loop, clock, drive, _, _ = make(link=FakeLink(), require_gcs=True)
    step(loop, clock, 10)
    assert stopped(drive) and S.GCS_LOST in loop.last_reasons


def test_piled_up_overruns_stop_the_next_cycle_and_clear():
    loop, clock, drive, _, feats = make(max_consecutive_overruns=3)
    loop.run(max_cycles=10)
    assert moving(drive)
    feats.spend_ns = int(1.5 * PERIOD)  # every cycle now ends after the next deadline
    loop.run(max_cycles=3)
    assert loop.stats.overruns == 3 and moving(drive)
    feats.spend_ns = 0
    loop.run(max_cycles=1)
    assert stopped(drive) and S.OVERRUNS in loop.last_reasons
    loop.run(max_cycles=6)
    assert moving(drive)


def test_not_armed_means_no_motion_and_inactive_drive():
    loop, clock, drive, _, _ = make()
    loop.safety.disarm()
    step(loop, clock, 10)
    assert stopped(drive) and drive.state == "configured"
    assert S.NOT_ARMED in loop.last_reasons


def test_request_stop_stops_within_one_cycle_and_shutdown_deactivates():
    loop, clock, drive, _, _ = make()
    warm(loop, clock, drive)
    loop.request_stop("SIGTERM")
    step(loop, clock)
    assert stopped(drive)
    loop.shutdown()
    assert drive.state == "configured"


def test_run_skips_missed_deadlines_instead_of_bursting():
    loop, clock, drive, _, feats = make()
    feats.spend_ns = int(2.5 * PERIOD)
    out = loop.run(max_cycles=5)
    assert out["cycles"] == 5
    assert loop.stats.skipped_deadlines >= 5
    # deadlines stay on the absolute grid t0 + k * period
    assert (clock.now_ns() - 10**9) % PERIOD == int(2.5 * PERIOD) % PERIOD
