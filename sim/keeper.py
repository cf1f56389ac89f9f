"""The goalkeeper's behaviour: move to the ball at ``speed_fraction * VMAX_MPS``.

A pure function used by the pybullet world and by the fast simulator alike, so both keepers
behave the same. Decisions (documented because the paper says only "a basic behaviour of
moving to the ball"):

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

import numpy as np

from spec.field import GOAL_HALF_WIDTH_M, GOAL_LINE_X_M, ROBOT_LENGTH_M, VMAX_MPS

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


def keeper_target(ball_x, ball_y, front_x: float = GUARD_X_MIN_M, wait_x: float = GUARD_X_MIN_M):
    """Where the keeper heads for (arrays ok): the ball clamped into the guard area while the
    ball is in it (``ball_x >= front_x``), else ``(wait_x, ball_y)``, y clamped to the area
    (:data:`KEEPER_RULES`)."""
    ball_x = np.asarray(ball_x, float)
    tx = np.where(ball_x >= front_x, np.clip(ball_x, front_x, GUARD_X_MAX_M), wait_x)
    ty = np.clip(ball_y, -GUARD_Y_MAX_M, GUARD_Y_MAX_M)
    return tx, ty


def keeper_velocity(keeper_x, keeper_y, ball_x, ball_y, speed_fraction,
                    rule: tuple[float, float] = KEEPER_RULES["box"]):
    """World-frame velocity command of the keeper, saturated at ``speed_fraction * VMAX``,
    towards :func:`keeper_target` under ``rule`` (``(front_x, wait_x)``).

    Returns:
        ``(vx_world_mps, vy_world_mps)``, broadcast over the inputs.
    """
    tx, ty = keeper_target(np.asarray(ball_x, float), np.asarray(ball_y, float), *rule)
    dx, dy = tx - keeper_x, ty - keeper_y
    vx, vy = KEEPER_GAIN_PER_S * dx, KEEPER_GAIN_PER_S * dy
    vmax = np.clip(np.asarray(speed_fraction, float), 0.0, 1.0) * VMAX_MPS
    norm = np.hypot(vx, vy)
    scale = np.where(norm > vmax, vmax / np.maximum(norm, 1e-12), 1.0)
    return vx * scale, vy * scale


def world_to_body(vx_world, vy_world, yaw):
    """Rotate a world-frame velocity into the robot frame of heading ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return c * vx_world + s * vy_world, -s * vx_world + c * vy_world
