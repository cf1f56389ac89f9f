"""Ground-truth policies for the pybullet world and a trial runner.

* :class:`ScriptedShooter` (``--policy scripted``): from the true poses it drives round behind
  the ball on the line from the ball to an aim point in the goal (the side away from the
  keeper), then pushes the ball along that line with the flat bumper. It uses only the 7
  actions of :data:`spec.kinematics.ACTIONS`, as the learner does. It is a baseline and a test
  driver, not a perfect player: a fast keeper can still block it.
* :class:`RandomPolicy` (``--policy random``): a uniformly random action, held for
  ``hold_periods`` control periods.
* :func:`run_trial`: one trial, a policy decision every ``CONTROL_PERIOD_S``.

The decision functions are pure: :func:`shooter_action` maps poses to an action index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from spec.field import (
    BALL_RADIUS_M,
    CONTROL_PERIOD_S,
    GOAL_HALF_WIDTH_M,
    GOAL_LINE_X_M,
    HALF_LENGTH_M,
    HALF_WIDTH_M,
    ROBOT_LENGTH_M,
)
from spec.kinematics import ACTIONS, NUM_ACTIONS, action_index, action_to_modules

AIM_OFFSET_M = 0.45  #: aim this far from the goal's centre line, on the side away from the keeper
LOOKAHEAD_M = 0.35  #: pursuit carrot distance along the approach line
ALIGNED_LATERAL_M = 0.12  #: lateral offset from the line below which the robot goes for the ball
ORBIT_RADIUS_M = 0.55  #: circle round the ball at this distance to get behind it
ORBIT_STEP_RAD = 0.9  #: orbit target: this far round the circle from the robot
FIELD_MARGIN_M = 0.25  #: targets are kept this far inside the walls
BACKOFF_PERIODS = 8  #: decisions spent reversing away from a wall
HEADING_DEADBAND_RAD = 0.08  #: steer straight inside this heading error
WALL_BACKOFF_M = 0.12  #: reverse when the bumper is this close to a wall it faces


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def aim_point(keeper_y: float) -> tuple[float, float]:
    """Where the shot goes: inside the goal, on the side of the mouth away from the keeper."""
    side = -1.0 if keeper_y > 0 else 1.0
    return GOAL_LINE_X_M + 0.2, side * min(AIM_OFFSET_M, GOAL_HALF_WIDTH_M - BALL_RADIUS_M)


@dataclass(frozen=True, slots=True)
class ShooterState:
    """The scripted shooter's memory: pushing or not, and reverse periods left."""

    pushing: bool = False
    backoff_left: int = 0


def shooter_action(learner: tuple[float, float, float], ball: tuple[float, float],
                   keeper: tuple[float, float, float],
                   state: ShooterState = ShooterState()) -> tuple[int, ShooterState]:
    """The scripted shooter's action index (0..6) and next state, from true poses (m, rad).

    Away from the ball's approach line it orbits the ball at :data:`ORBIT_RADIUS_M` towards
    the point behind it (so it never drives through the ball sideways); on the line it
    pursues a carrot beyond the ball (pushing it); a bumper against a wall makes it reverse,
    turning towards its target, for :data:`BACKOFF_PERIODS` decisions.
    """
    x, y, yaw = learner
    bx, by = ball
    ax, ay = aim_point(keeper[1])
    gx, gy = ax - bx, ay - by
    norm = math.hypot(gx, gy) or 1.0
    gx, gy = gx / norm, gy / norm
    nx, ny = -gy, gx
    rx, ry = x - bx, y - by
    along, lat = rx * gx + ry * gy, rx * nx + ry * ny
    contact = ROBOT_LENGTH_M / 2 + BALL_RADIUS_M
    if state.pushing:
        pushing = abs(lat) < 2 * ALIGNED_LATERAL_M and along < 0.05
    else:
        pushing = abs(lat) < ALIGNED_LATERAL_M and along < -contact + 0.05
    if pushing:
        t = min(along + LOOKAHEAD_M, 0.3)  # carrot beyond the ball: push it along the line
        tx, ty = bx + gx * t, by + gy * t
    else:
        th_r = math.atan2(ry, rx)
        th_b = math.atan2(-gy, -gx)
        th_t = th_r + max(-ORBIT_STEP_RAD, min(ORBIT_STEP_RAD, _wrap(th_b - th_r)))
        tx, ty = bx + ORBIT_RADIUS_M * math.cos(th_t), by + ORBIT_RADIUS_M * math.sin(th_t)
    tx = max(-HALF_LENGTH_M + FIELD_MARGIN_M, min(HALF_LENGTH_M - FIELD_MARGIN_M, tx))
    ty = max(-HALF_WIDTH_M + FIELD_MARGIN_M, min(HALF_WIDTH_M - FIELD_MARGIN_M, ty))
    err = _wrap(math.atan2(ty - y, tx - x) - yaw)
    backoff = state.backoff_left
    if backoff == 0:
        fx = x + math.cos(yaw) * ROBOT_LENGTH_M / 2
        fy = y + math.sin(yaw) * ROBOT_LENGTH_M / 2
        near_x = HALF_LENGTH_M - abs(fx) < WALL_BACKOFF_M and math.cos(yaw) * fx > 0
        near_y = HALF_WIDTH_M - abs(fy) < WALL_BACKOFF_M and math.sin(yaw) * fy > 0
        in_mouth = abs(fy) < GOAL_HALF_WIDTH_M - 0.1 and fx > 0
        # The ball right ahead but not on the approach line: back off rather than shove it
        # the wrong way.
        c, sn = math.cos(yaw), math.sin(yaw)
        ball_fwd, ball_side = -(rx * c + ry * sn), -(-rx * sn + ry * c)
        ball_ahead = not pushing and 0 < ball_fwd < contact + 0.12 and abs(ball_side) < 0.25
        if near_y or (near_x and not in_mouth) or ball_ahead:
            backoff = BACKOFF_PERIODS
    if backoff > 0:
        # Reversing with phi = -1 turns the heading counter-clockwise.
        phi = 0 if abs(err) < HEADING_DEADBAND_RAD else (-1 if err > 0 else 1)
        return action_index(-1, phi), ShooterState(False, backoff - 1)
    phi = 0 if abs(err) < HEADING_DEADBAND_RAD else (1 if err > 0 else -1)
    return action_index(1, phi), ShooterState(pushing, 0)


class ScriptedShooter:
    """Policy object over :func:`shooter_action` (keeps its :class:`ShooterState`)."""

    name = "scripted"

    def __init__(self) -> None:
        self.state = ShooterState()

    def reset(self) -> None:
        self.state = ShooterState()

    def act(self, poses: dict) -> int:
        a, self.state = shooter_action(poses["learner"], poses["ball"], poses["keeper"],
                                       self.state)
        return a


class RandomPolicy:
    """Uniformly random actions, each held for ``hold_periods`` decisions (seeded)."""

    name = "random"

    def __init__(self, seed: int = 0, hold_periods: int = 5) -> None:
        if hold_periods < 1:
            raise ValueError(f"hold_periods must be >= 1, got {hold_periods}")
        self._rng = np.random.default_rng(seed)
        self.hold_periods = hold_periods
        self._left = 0
        self._action = 0

    def reset(self) -> None:
        self._left = 0

    def act(self, poses: dict) -> int:
        if self._left == 0:
            self._action = int(self._rng.integers(NUM_ACTIONS))
            self._left = self.hold_periods
        self._left -= 1
        return self._action


POLICIES = {"scripted": ScriptedShooter, "random": RandomPolicy}


def make_policy(name: str, seed: int = 0):
    """A policy by name (``"scripted"`` or ``"random"``)."""
    if name == "scripted":
        return ScriptedShooter()
    if name == "random":
        return RandomPolicy(seed)
    raise ValueError(f"unknown policy {name!r}; valid policies: {', '.join(sorted(POLICIES))}")


@dataclass
class TrialResult:
    """Outcome of one trial.

    Attributes:
        outcome: ``"goal"``, ``"ball_out"`` or ``"timeout"``.
        length_s: simulated time until the outcome.
        collisions: robot-robot contacts entered during the trial.
        start: the start poses (``sim.rules.Starts.row`` keys).
        actions: the action index of every control period.
    """

    outcome: str
    length_s: float
    collisions: int
    start: dict
    actions: list[int] = field(default_factory=list, repr=False)


def run_trial(world, policy, start: dict | None = None,
              period_s: float = CONTROL_PERIOD_S) -> TrialResult:
    """Run one trial in a :class:`sim.world.PybulletWorld` until goal, ball out or time-out.

    Args:
        world: the world (reset here with ``start``; None samples from its rng).
        policy: has ``reset()`` and ``act(poses) -> action index``.
        start: start poses, or None.
        period_s: control period (one decision per period, held).
    """
    start = world.reset(start)
    policy.reset()
    collisions = 0
    actions: list[int] = []
    while not world.done:
        a = int(policy.act(world.poses()))
        if not 0 <= a < NUM_ACTIONS:
            raise ValueError(f"policy returned action {a}; valid actions are 0..{NUM_ACTIONS - 1}")
        actions.append(a)
        speed, steer = action_to_modules(ACTIONS[a].v, ACTIONS[a].phi)
        world.apply_module_command("learner", speed, steer)
        collisions += world.step(period_s).count("collision")
    length = (world.outcome_time_ns or world.time_ns) / 1e9
    return TrialResult(str(world.outcome), length, collisions, start, actions)
