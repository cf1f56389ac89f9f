import math

import numpy as np
import pytest

from spec.field import MAX_STEER_RAD, MODULE_POSITIONS_M, VMAX_MPS, WHEELBASE_M
from spec.kinematics import (
    ACTIONS,
    NUM_ACTIONS,
    action_index,
    action_to_modules,
    action_to_twist,
    integrate_pose,
    modules_to_twist,
    twist_to_modules,
)

POS = np.asarray(MODULE_POSITIONS_M)


def wheel_velocities(speed, steer):
    return np.stack([speed * np.cos(steer), speed * np.sin(steer)], -1)


@pytest.mark.parametrize("action", ACTIONS, ids=lambda a: a.name)
def test_every_wheel_consistent_with_one_twist_for_each_action(action):
    vx, vy, om = action_to_twist(action.v, action.phi)
    speed, steer = action_to_modules(action.v, action.phi)
    vel = wheel_velocities(speed, steer)
    expected = np.stack([vx - om * POS[:, 1], vy + om * POS[:, 0]], -1)
    np.testing.assert_allclose(vel, expected, atol=1e-12)


def test_turning_actions_share_one_icr_on_the_lateral_axis():
    speed, steer = action_to_modules(1, 1)
    # Each wheel's normal line passes through the ICR at (0, R).
    r = (WHEELBASE_M / 2) / math.tan(MAX_STEER_RAD)
    for (x, y), a in zip(POS, steer):
        # Direction from ICR to wheel is perpendicular to the wheel's rolling direction.
        d = np.array([x, y - r])
        assert abs(d @ np.array([math.cos(a), math.sin(a)])) < 1e-12
    assert steer[0] > 0 and steer[2] < 0, "front and rear axles steer in opposite phase"


def test_seven_actions_are_distinct_and_v0_is_stop():
    twists = {tuple(np.round(action_to_twist(a.v, a.phi), 12)) for a in ACTIONS}
    assert len(twists) == NUM_ACTIONS == 7
    assert action_index(0, 1) == action_index(0, -1) == action_index(0, 0) == 0
    with pytest.raises(ValueError, match="codes"):
        action_index(2, 0)


@pytest.mark.parametrize("seed", range(5))
def test_inverse_recovers_the_twist(seed):
    rng = np.random.default_rng(seed)
    vx, vy, om = rng.normal(size=3) * [0.5, 0.3, 2.0]
    speed, steer = twist_to_modules(vx, vy, om)
    assert np.all(np.abs(steer) <= math.pi / 2 + 1e-12)
    np.testing.assert_allclose(modules_to_twist(speed, steer), (vx, vy, om), atol=1e-12)


def test_backward_keeps_wheels_facing_forward_with_negative_speed():
    speed, steer = action_to_modules(-1, 0)
    np.testing.assert_allclose(speed, -VMAX_MPS)
    np.testing.assert_allclose(steer, 0.0, atol=1e-12)


def test_integrate_pose_follows_the_arc():
    vx, _, om = action_to_twist(1, 1)
    radius = vx / om
    x, y, yaw = integrate_pose(0.0, 0.0, 0.0, vx, 0.0, om, math.pi / om)  # half a circle
    assert x == pytest.approx(0.0, abs=1e-9) and y == pytest.approx(2 * radius)
    assert abs(abs(float(yaw)) - math.pi) < 1e-9
