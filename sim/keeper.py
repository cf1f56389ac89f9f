"""The goalkeeper's behaviour: move to the ball at ``speed_fraction * VMAX_MPS``.

One definition (:func:`keeper_step_velocity`) used by the pybullet world, the fast
simulator's compiled kernel and its numpy oracle alike, so all keepers behave the same.
Decisions (documented because the paper says only "a basic behaviour of moving to the
ball"):

* The keeper chases the ball inside its guard area (a box in front of its goal): its target
  is the ball's position clamped into that box. Outside the box it waits, at the box's front
  edge (rule ``"box"``, the default) or on its guard line at the box's back (rule
  ``"guard"``), level with the ball; rule ``"line"`` never leaves the guard line
  (:data:`KEEPER_RULES`). It is a goalkeeper, so it does not leave its goal to chase the
  ball across the field (a keeper that drives at the ball and parks on it made the task
  unlearnable in a study of the task).
* It drives in crab mode (all modules steered alike, heading fixed, facing the field), so it
  can move sideways like a keeper does; its speed is proportional to the distance to its
  target, saturated at ``speed_fraction * VMAX_MPS``.
* At ``speed_fraction = 0`` it stands where the trial put it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from spec.field import GOAL_HALF_WIDTH_M, GOAL_LINE_X_M, ROBOT_LENGTH_M, VMAX_MPS
from spec.numba_jit import jit

#: Guard area (world frame): the box the keeper's centre stays in.
GUARD_X_MIN_M = GOAL_LINE_X_M - 1.0
GUARD_X_MAX_M = GOAL_LINE_X_M - ROBOT_LENGTH_M / 2 - 0.05
GUARD_Y_MAX_M = GOAL_HALF_WIDTH_M + 0.25
KEEPER_YAW_RAD = np.pi  #: faces the field (-x)
KEEPER_GAIN_PER_S = 3.0  #: proportional gain, (m/s) per m of distance
#: The keeper's rules, by name: ``(front_x, wait_x)`` (world x, m). While the ball is in
#: the guard area (``ball_x >= front_x``) the keeper heads for the ball clamped into the area;
#: while it is outside, for ``(wait_x, ball_y)`` (y clamped). ``"box"``: it waits at the
#: area's front edge; ``"line"``: it never leaves its guard line (the area's back edge);
#: ``"guard"``: it waits on its guard line and comes out for a ball inside the area.
KEEPER_RULES = {"box": (GUARD_X_MIN_M, GUARD_X_MIN_M), "line": (GUARD_X_MAX_M, GUARD_X_MAX_M),
                "guard": (GUARD_X_MIN_M, GUARD_X_MAX_M)}


def keeper_rule_edges(rule: str) -> tuple[float, float]:
    """``(front_x, wait_x)`` of a keeper rule (:data:`KEEPER_RULES`)."""
    try:
        return KEEPER_RULES[rule]
    except KeyError:
        raise ValueError(f"unknown keeper rule {rule!r}; use one of {sorted(KEEPER_RULES)}") \
            from None


@numba.njit(inline="always")
def keeper_step_velocity(keeper_x: float, keeper_y: float, ball_x: float, ball_y: float,
                         vmax_mps: float, front_x: float, wait_x: float) -> tuple[float, float]:
    """The keeper's rule for one keeper (scalars; compiled, and inlined into the fast
    simulator's kernel): the world-frame velocity command towards its target, saturated at
    ``vmax_mps``.

    The target is the ball clamped into the guard area while the ball is in it
    (``ball_x >= front_x``), else ``(wait_x, ball_y)``, y clamped to the area
    (:data:`KEEPER_RULES`); the command is :data:`KEEPER_GAIN_PER_S` times the distance.

    Returns:
        ``(vx_world_mps, vy_world_mps)``.
    """
    tx = min(max(ball_x, front_x), GUARD_X_MAX_M) if ball_x >= front_x else wait_x
    ty = min(max(ball_y, -GUARD_Y_MAX_M), GUARD_Y_MAX_M)
    vx, vy = KEEPER_GAIN_PER_S * (tx - keeper_x), KEEPER_GAIN_PER_S * (ty - keeper_y)
    norm = math.hypot(vx, vy)
    if norm > vmax_mps:
        sc = vmax_mps / max(norm, 1e-12)
        vx, vy = vx * sc, vy * sc
    return vx, vy


@jit
def _keeper_velocities(kx, ky, bx, by, vmax, front_x, wait_x, out_x, out_y):
    for i in range(kx.shape[0]):
        out_x[i], out_y[i] = keeper_step_velocity(kx[i], ky[i], bx[i], by[i], vmax[i],
                                                  front_x, wait_x)


def keeper_velocity(keeper_x, keeper_y, ball_x, ball_y, speed_fraction,
                    rule: tuple[float, float] = KEEPER_RULES["box"]):
    """World-frame velocity command of the keeper(s) under ``rule`` (``(front_x, wait_x)``),
    saturated at ``speed_fraction * VMAX_MPS``: :func:`keeper_step_velocity` over arrays.

    Returns:
        ``(vx_world_mps, vy_world_mps)``, broadcast over the inputs.
    """
    kx, ky, bx, by, sf = np.broadcast_arrays(*(np.asarray(v, float) for v in (
        keeper_x, keeper_y, ball_x, ball_y, speed_fraction)))
    shape = kx.shape
    vmax = np.clip(sf, 0.0, 1.0).ravel() * VMAX_MPS
    out_x, out_y = np.empty(vmax.shape), np.empty(vmax.shape)
    _keeper_velocities(np.ascontiguousarray(kx).ravel(), np.ascontiguousarray(ky).ravel(),
                       np.ascontiguousarray(bx).ravel(), np.ascontiguousarray(by).ravel(),
                       vmax, float(rule[0]), float(rule[1]), out_x, out_y)
    return out_x.reshape(shape), out_y.reshape(shape)


def world_to_body(vx_world, vy_world, yaw):
    """Rotate a world-frame velocity into the robot frame of heading ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return c * vx_world + s * vy_world, -s * vx_world + c * vy_world
