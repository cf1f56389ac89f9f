"""Pure safety rules: stop conditions, command and slew limits, arm state and e-stop latch."""

from __future__ import annotations

import numpy as np
import pytest

from hal.types import DriveCommand
from robot import safety as S

MS = 1_000_000


def reasons(**over):
    args = dict(now_ns=1000 * MS, frame_stamp_ns=990 * MS, drive_faults=(),
                consecutive_overruns=0, features_finite=True, gcs_heartbeat_ns=999 * MS,
                armed=True, estop_latched=False)
    args.update(over)
    return S.stop_reasons(S.SafetyConfig(require_gcs=True), **args)


def test_stop_reasons_empty_when_everything_is_healthy():
    assert reasons() == ()


@pytest.mark.parametrize("over, reason", [
    ({"frame_stamp_ns": 799 * MS}, S.FRAME_STALE),
    ({"frame_stamp_ns": None}, S.FRAME_STALE),
    ({"drive_faults": ("front_left_drive: heartbeat lost",)}, S.DRIVE_FAULT),
    ({"consecutive_overruns": 3}, S.OVERRUNS),
    ({"features_finite": False}, S.NONFINITE),
    ({"gcs_heartbeat_ns": 1000 * MS - 3001 * MS}, S.GCS_LOST),
    ({"gcs_heartbeat_ns": None}, S.GCS_LOST),
    ({"armed": False}, S.NOT_ARMED),
    ({"estop_latched": True}, S.ESTOP),
])
def test_stop_reasons_name_each_condition(over, reason):
    assert reason in reasons(**over)


def test_stop_reasons_frame_exactly_at_timeout_still_allows_motion():
    assert reasons(frame_stamp_ns=800 * MS) == ()


def test_stop_reasons_gcs_ignored_when_not_required():
    cfg = S.SafetyConfig(require_gcs=False)
    out = S.stop_reasons(cfg, now_ns=10**10, frame_stamp_ns=10**10, drive_faults=(),
                         consecutive_overruns=0, features_finite=True, gcs_heartbeat_ns=None,
                         armed=True, estop_latched=False)
    assert out == ()


def test_limit_command_clips_speed_and_steer_to_limits():
    cfg = S.SafetyConfig(max_speed_mps=0.5, max_steer_rad=1.0, max_accel_mps2=1e6,
                         max_steer_rate_rps=1e6)
    cmd = DriveCommand.from_arrays(np.array([2.0, -2.0, 0.1, 0.0]), np.array([3, -3, 0.5, 0]))
    out = S.limit_command(cfg, cmd, DriveCommand.stop(), 0.1)
    assert out.speeds() == pytest.approx([0.5, -0.5, 0.1, 0.0])
    assert out.steers() == pytest.approx([1.0, -1.0, 0.5, 0.0])


def test_limit_command_slew_limits_from_previous():
    cfg = S.SafetyConfig(max_accel_mps2=2.0, max_steer_rate_rps=1.0)
    cmd = DriveCommand.from_arrays(np.full(4, 0.5), np.full(4, 0.8))
    out = S.limit_command(cfg, cmd, DriveCommand.stop(), 0.05)
    assert out.speeds() == pytest.approx([0.1] * 4)
    assert out.steers() == pytest.approx([0.05] * 4)
    out2 = S.limit_command(cfg, cmd, out, 0.05)
    assert out2.speeds() == pytest.approx([0.2] * 4)


def test_limit_command_refuses_nonfinite():
    cmd = DriveCommand.from_arrays(np.array([np.nan, 0, 0, 0]), np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        S.limit_command(S.SafetyConfig(), cmd, DriveCommand.stop(), 0.1)


def test_estop_latch_refuses_arm_until_local_reset():
    mon = S.SafetyMonitor(S.SafetyConfig(auto_arm=True))
    assert mon.armed
    mon.estop("forced disarm")
    assert not mon.armed and mon.estop_latched
    ok, why = mon.arm()
    assert not ok and "local reset" in why
    mon.disarm()
    assert mon.estop_latched  # a disarm does not clear it either
    mon.local_reset()
    assert not mon.armed  # reset does not arm by itself
    assert mon.arm()[0] and mon.armed


def test_overrun_count_resets_on_an_on_time_cycle():
    mon = S.SafetyMonitor()
    for _ in range(3):
        mon.note_cycle(True)
    assert mon.consecutive_overruns == 3
    mon.note_cycle(False)
    assert mon.consecutive_overruns == 0


@pytest.mark.parametrize("key, value", [("frame_timeout_s", 0.0), ("max_accel_mps2", -1.0),
                                        ("max_steer_rad", 4.0),
                                        ("max_consecutive_overruns", 0)])
def test_config_rejects_out_of_range(key, value):
    with pytest.raises(ValueError, match=key):
        S.SafetyConfig(**{key: value})
