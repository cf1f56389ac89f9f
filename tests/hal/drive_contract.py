"""The drive contract: one test class every drive backend runs (fake, pybullet, CAN).

A backend's test module subclasses :class:`DriveContract` and provides the ``drive`` fixture
(a configured, not yet active drive) and ``settle(drive, seconds)``, which lets the backend's
time pass (steps a simulator, or waits for the bus). ``tracking_tolerance`` says how close the
measured state must come to the applied command after one settle.
"""

from __future__ import annotations

import math

import pytest

from hal.errors import DeviceNotActiveError, InvalidCommandError
from hal.types import MODULE_NAMES, DriveCommand, WheelCommand


def uniform(speed: float, steer: float) -> DriveCommand:
    return DriveCommand(tuple(WheelCommand(speed, steer) for _ in MODULE_NAMES))


class DriveContract:
    tracking_tolerance = 0.05  # m/s and rad
    settle_s = 0.5

    def settle(self, drive, seconds: float) -> None:  # overridden by backends with time
        pass

    def test_write_before_activate_is_refused(self, drive):
        with pytest.raises(DeviceNotActiveError, match="activate"):
            drive.write(uniform(0.1, 0.0))

    def test_lifecycle_transitions_are_idempotent(self, drive):
        drive.configure()
        drive.activate()
        drive.activate()
        assert drive.state == "active"
        drive.deactivate()
        drive.deactivate()
        assert drive.state == "configured"
        drive.close()
        drive.close()
        assert drive.state == "closed"

    def test_read_reports_four_modules_with_integer_stamps(self, drive):
        state = drive.read()
        assert len(state.modules) == 4
        for m in state.modules:
            assert isinstance(m.speed_stamp_ns, int) and isinstance(m.steer_stamp_ns, int)
            assert math.isfinite(m.speed_mps) and math.isfinite(m.steer_rad)

    def test_command_outside_limits_is_clipped_and_applied_value_returned(self, drive):
        drive.activate()
        lim = drive.limits
        applied = drive.write(uniform(10 * lim.max_speed_mps, -10.0))
        assert applied.speeds() == pytest.approx([lim.max_speed_mps] * 4)
        assert applied.steers() == pytest.approx([-lim.max_steer_rad] * 4)

    def test_measured_state_tracks_the_command(self, drive):
        drive.activate()
        cmd = uniform(0.3, 0.2)
        drive.write(cmd)
        self.settle(drive, self.settle_s)
        drive.write(cmd)
        state = drive.read()
        for m in state.modules:
            assert m.speed_mps == pytest.approx(0.3, abs=self.tracking_tolerance)
            assert m.steer_rad == pytest.approx(0.2, abs=self.tracking_tolerance)
        assert not state.has_fault, state.all_faults()

    def test_nan_command_is_refused_and_the_drive_stops(self, drive):
        drive.activate()
        drive.write(uniform(0.3, 0.0))
        self.settle(drive, self.settle_s)
        with pytest.raises(InvalidCommandError, match="NaN"):
            drive.write(uniform(float("nan"), 0.0))
        assert drive.last_applied.speeds() == pytest.approx([0.0] * 4)
        self.settle(drive, self.settle_s)
        for m in drive.read().modules:
            assert m.speed_mps == pytest.approx(0.0, abs=self.tracking_tolerance)

    def test_deactivate_stops_the_motors(self, drive):
        drive.activate()
        drive.write(uniform(0.3, 0.0))
        self.settle(drive, self.settle_s)
        drive.deactivate()
        self.settle(drive, self.settle_s)
        for m in drive.read().modules:
            assert m.speed_mps == pytest.approx(0.0, abs=self.tracking_tolerance)
        with pytest.raises(DeviceNotActiveError):
            drive.write(uniform(0.1, 0.0))

    def test_context_manager_closes(self, drive):
        with drive as d:
            d.activate()
            d.write(uniform(0.1, 0.0))
        assert drive.state == "closed"
