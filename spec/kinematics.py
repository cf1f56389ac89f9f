"""4-wheel-steering kinematics: pure, vectorised numpy functions.

The paper's action ``u = [v, phi]``, ``v, phi in {-1, 0, 1}``, means a drive speed of
``v * VMAX_MPS`` and a steering angle of ``phi * MAX_STEER_RAD``. The chassis steers front and
rear axles in opposite phase, so the instantaneous centre of rotation (ICR) lies on the lateral
line through the chassis centre, at ``R = (WHEELBASE / 2) / tan(delta)``; the body twist is
``vx = v``, ``vy = 0``, ``omega = v * tan(delta) / (WHEELBASE / 2)``. Every wheel's angle and
speed then follow from that one rigid-body twist, so all four are consistent with one ICR.

With ``v = 0`` steering does nothing, so the 9 pairs give the 7 distinct actions of
:data:`ACTIONS`.

The fast simulator, the pybullet world, the HAL drivers, safety and the learner share this
one definition (:mod:`spec` imports nothing of ours).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spec.field import MAX_STEER_RAD, MODULE_POSITIONS_M, VMAX_MPS, WHEELBASE_M


@dataclass(frozen=True, slots=True)
class Action:
    """One of the 7 distinct actions: a name and its codes ``v, phi in {-1, 0, 1}``."""

    index: int
    name: str
    v: int
    phi: int


#: The 7 distinct actions, indexed 0..6 (the Q-table's action axis).
ACTIONS: tuple[Action, ...] = (
    Action(0, "stop", 0, 0),
    Action(1, "forward", 1, 0),
    Action(2, "forward_left", 1, 1),
    Action(3, "forward_right", 1, -1),
    Action(4, "backward", -1, 0),
    Action(5, "backward_left", -1, 1),
    Action(6, "backward_right", -1, -1),
)
NUM_ACTIONS = len(ACTIONS)
ACTION_BY_NAME = {a.name: a for a in ACTIONS}
#: codes of every action as arrays, shape (7,)
ACTION_V = np.array([a.v for a in ACTIONS], dtype=float)
ACTION_PHI = np.array([a.phi for a in ACTIONS], dtype=float)

_POS = np.asarray(MODULE_POSITIONS_M, dtype=float)  # (4, 2)


def action_index(v: int, phi: int) -> int:
    """The action index of the codes ``(v, phi)``; ``v = 0`` is stop whatever ``phi``."""
    if v not in (-1, 0, 1) or phi not in (-1, 0, 1):
        raise ValueError(f"action codes must be in {{-1, 0, 1}}, got v={v!r}, phi={phi!r}")
    if v == 0:
        return 0
    for a in ACTIONS:
        if a.v == v and a.phi == phi:
            return a.index
    raise AssertionError("unreachable: every (v, phi) with v != 0 is in ACTIONS")


def action_to_twist(v, phi, vmax_mps: float = VMAX_MPS, max_steer_rad: float = MAX_STEER_RAD):
    """Body twist for action codes (scalars or arrays).

    Returns:
        ``(vx_mps, vy_mps, omega_rps)`` in the robot frame (x forward, y left).
    """
    v = np.asarray(v, dtype=float)
    phi = np.asarray(phi, dtype=float)
    vx = v * vmax_mps
    omega = vx * np.tan(phi * max_steer_rad) / (WHEELBASE_M / 2)
    return vx, np.zeros_like(vx), omega


def twist_of_action(index, vmax_mps: float = VMAX_MPS, max_steer_rad: float = MAX_STEER_RAD):
    """Body twist for action index/indices 0..6."""
    idx = np.asarray(index)
    return action_to_twist(ACTION_V[idx], ACTION_PHI[idx], vmax_mps, max_steer_rad)


def twist_to_modules(vx, vy, omega, hold_steer_rad=None, eps: float = 1e-9):
    """Per-module speed and steering angle for a body twist (inverse kinematics).

    Each wheel's velocity is the rigid-body velocity at its position,
    ``(vx - omega * y_i, vy + omega * x_i)``. Angles are folded into ``[-pi/2, pi/2]`` with the
    speed's sign flipped, so that reversing does not turn the wheels around. A wheel that does
    not move keeps ``hold_steer_rad`` (default 0).

    Args:
        vx, vy, omega: twist(s), broadcastable, shape ``S``.
        hold_steer_rad: steering to keep for wheels at rest, broadcastable to ``S + (4,)``.

    Returns:
        ``(speed_mps, steer_rad)``, each of shape ``S + (4,)``.
    """
    vx = np.asarray(vx, dtype=float)[..., None]
    vy = np.asarray(vy, dtype=float)[..., None]
    om = np.asarray(omega, dtype=float)[..., None]
    wx = vx - om * _POS[:, 1]
    wy = vy + om * _POS[:, 0]
    speed = np.hypot(wx, wy)
    angle = np.arctan2(wy, wx)
    flip = np.abs(angle) > np.pi / 2 + 1e-12
    angle = np.where(flip, angle - np.sign(angle) * np.pi, angle)
    speed = np.where(flip, -speed, speed)
    still = np.abs(speed) < eps
    hold = 0.0 if hold_steer_rad is None else np.asarray(hold_steer_rad, dtype=float)
    angle = np.where(still, hold, angle)
    speed = np.where(still, 0.0, speed)
    return speed, angle


def action_to_modules(v, phi, vmax_mps: float = VMAX_MPS, max_steer_rad: float = MAX_STEER_RAD):
    """Per-module ``(speed_mps, steer_rad)``, each shape ``S + (4,)``, for action codes."""
    return twist_to_modules(*action_to_twist(v, phi, vmax_mps, max_steer_rad))


def modules_to_twist(speed_mps, steer_rad):
    """Odometry: the body twist that best explains measured module states (least squares).

    Args:
        speed_mps, steer_rad: shape ``S + (4,)``.

    Returns:
        ``(vx_mps, vy_mps, omega_rps)``, each shape ``S``.
    """
    s = np.asarray(speed_mps, dtype=float)
    a = np.asarray(steer_rad, dtype=float)
    wx, wy = s * np.cos(a), s * np.sin(a)
    # Unknowns (vx, vy, omega); equations wx_i = vx - omega*y_i, wy_i = vy + omega*x_i.
    # The normal equations are diagonal because the module layout is centred and symmetric.
    xs, ys = _POS[:, 0], _POS[:, 1]
    n = len(xs)
    vx = wx.sum(-1) / n
    vy = wy.sum(-1) / n
    omega = ((wy * xs).sum(-1) - (wx * ys).sum(-1)) / (xs @ xs + ys @ ys)
    return vx, vy, omega


def integrate_pose(x, y, yaw, vx, vy, omega, dt: float):
    """Advance planar pose(s) by a constant body twist for ``dt`` seconds (exact arc).

    Returns:
        ``(x, y, yaw)`` after ``dt``, yaw wrapped to ``(-pi, pi]``.
    """
    x, y, yaw = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    vx, vy, omega = (np.asarray(a, dtype=float) for a in (vx, vy, omega))
    dth = omega * dt
    small = np.abs(dth) < 1e-9
    safe = np.where(small, 1.0, dth)
    # Body-frame displacement of a constant twist over dt.
    sa = np.where(small, 1.0 - dth**2 / 6, np.sin(safe) / safe)
    ca = np.where(small, dth / 2, (1 - np.cos(safe)) / safe)
    dxb = (vx * sa - vy * ca) * dt
    dyb = (vx * ca + vy * sa) * dt
    c, s = np.cos(yaw), np.sin(yaw)
    nx = x + c * dxb - s * dyb
    ny = y + s * dxb + c * dyb
    nyaw = wrap_angle(yaw + dth)
    return nx, ny, nyaw


#: The fastest wheel over the 7 actions: the outer wheels of a full-lock turn run about 1.6x
#: faster than the body's VMAX_MPS, so a drive that clipped module speeds at VMAX_MPS would
#: distort the commanded turn. Drives default to this rim-speed limit.
MODULE_SPEED_LIMIT_MPS = float(np.max(np.abs(action_to_modules(ACTION_V, ACTION_PHI)[0])))


def wrap_angle(a):
    """Wrap angle(s) to ``(-pi, pi]``."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)
