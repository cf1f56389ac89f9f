"""Hand-written controllers on image features: bring-up, tests, and exploration for identification.

They follow the :class:`robot.loop.Controller` protocol of
``learning.controller.LearnedController``: ``reset()`` and
``act(features (20,), stamp_ns) -> action index`` (``spec.kinematics.ACTIONS``). Feature layout
and normalisation: :mod:`spec.features` (ball ``area, x, y, radius``, goal ``area, x, y, 4
corners``, keeper ``area, x, y, width, height``); image x in ``[-1, 1]`` (positive to the
right), ``area > 0`` means visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spec.features import FEATURE_DIM, FEATURE_SLICES, OBJECTS
from spec.kinematics import ACTION_BY_NAME, NUM_ACTIONS

FORWARD = ACTION_BY_NAME["forward"].index
LEFT = ACTION_BY_NAME["forward_left"].index  # positive steering turns left
RIGHT = ACTION_BY_NAME["forward_right"].index
STOP = ACTION_BY_NAME["stop"].index


@dataclass(frozen=True, slots=True)
class ScriptedControllerConfig:
    """Gains of :class:`ScriptedController`.

    Attributes:
        dead_band: |aim x| (normalised image x) below which it drives straight.
        near_ball_y: ball centroid y (normalised, down positive) from which the ball counts
            as near and the aim blends towards the goal.
        dribble_s: after a near ball drops out of view (below the image: it is at the
            bumper), keep pushing toward the goal this long before searching again.
    """

    dead_band: float = 0.12
    near_ball_y: float = 0.35
    dribble_s: float = 2.0

    def __post_init__(self) -> None:
        if not 0 < self.dead_band < 1:
            raise ValueError(f"dead_band must be in (0, 1), got {self.dead_band}")
        if not -1 < self.near_ball_y < 1:
            raise ValueError(f"near_ball_y must be in (-1, 1), got {self.near_ball_y}")
        if not self.dribble_s >= 0:
            raise ValueError(f"dribble_s must be >= 0, got {self.dribble_s}")


def goal_aim_x(goal: np.ndarray, robot: np.ndarray) -> float:
    """Image x to aim the ball at: the middle of the widest part of the goal mouth that the
    keeper's silhouette leaves free (the mouth's centre when no keeper is in view). Pure."""
    left = min(goal[3], goal[9])  # tl_x, bl_x
    right = max(goal[5], goal[7])  # tr_x, br_x
    if robot[0] <= 0:
        return float(goal[1])
    k_left = robot[1] - robot[3]  # width is a fraction of W, x spans 2 W: half-width = w
    k_right = robot[1] + robot[3]
    gap_left = k_left - left
    gap_right = right - k_right
    if gap_left <= 0 and gap_right <= 0:
        return float(goal[1])
    if gap_left >= gap_right:
        return float((left + min(k_left, right)) / 2)
    return float((max(k_right, left) + right) / 2)


class ScriptedController:
    """Turn toward the ball, then push it toward the (free part of the) goal.

    Ball in view and far: steer to centre it. Ball near (low in the image): aim between the
    ball and the free part of the goal mouth. A near ball that drops out of view is under
    the camera, at the bumper: push it toward the goal (straight when the goal is not in
    view) for ``dribble_s``. Otherwise no ball in view: turn toward the side where it was
    last seen (right at first).
    """

    def __init__(self, config: ScriptedControllerConfig | None = None) -> None:
        self.config = config or ScriptedControllerConfig()
        self.reset()

    def reset(self) -> None:
        self._last_side = 1.0
        self._near_ns: int | None = None

    def _steer(self, aim: float) -> int:
        if aim > self.config.dead_band:
            return RIGHT
        if aim < -self.config.dead_band:
            return LEFT
        return FORWARD

    def act(self, features: np.ndarray, stamp_ns: int) -> int:
        f = np.asarray(features, dtype=float)
        if f.shape != (FEATURE_DIM,):
            raise ValueError(f"features must have shape ({FEATURE_DIM},), got {f.shape}")
        ball, goal, robot = (f[FEATURE_SLICES[o]] for o in OBJECTS)
        if ball[0] <= 0:
            if (self._near_ns is not None
                    and stamp_ns - self._near_ns <= self.config.dribble_s * 1e9):
                return self._steer(goal_aim_x(goal, robot) if goal[0] > 0 else 0.0)
            return RIGHT if self._last_side > 0 else LEFT
        bx, by = float(ball[1]), float(ball[2])
        self._last_side = 1.0 if bx > 0 else -1.0
        near = by >= self.config.near_ball_y
        self._near_ns = stamp_ns if near else None
        aim = bx
        if goal[0] > 0 and near:
            aim = 0.5 * bx + 0.5 * goal_aim_x(goal, robot)
        return self._steer(aim)

    def explain(self) -> dict:
        return {"module": "scripted"}


class ConstantController:
    """Always the same action (bring-up: check the drive's response to one action)."""

    def __init__(self, action: int = STOP) -> None:
        self.action = int(action)

    def reset(self) -> None:
        pass

    def act(self, features: np.ndarray, stamp_ns: int) -> int:
        return self.action

    def explain(self) -> dict:
        return {"module": "constant"}


@dataclass(frozen=True, slots=True)
class ExploreControllerConfig:
    """Settings of :class:`ExploreController`.

    Attributes:
        mean_hold: mean number of decisions an action is held (geometric; 5 = 0.5 s).
        seed: seed of its random generator.
    """

    mean_hold: float = 5.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.mean_hold >= 1:
            raise ValueError(f"mean_hold must be >= 1 decision, got {self.mean_hold}")


class ExploreController:
    """The paper's exploration for identification: a uniformly random action of the 7, held
    for a random number of decisions (a new draw with probability ``1 / mean_hold`` each
    decision, so holds are geometric with mean ``mean_hold``), whatever the features say.

    The same scheme as ``soccerbot collect`` in the fast simulator, so that a log of the robot
    loop (``soccerbot run --controller explore --record ...``) and a ``collect`` log identify
    the same way. The generator runs on across trials (``reset`` does not reseed): every trial
    explores differently, and a replay of the whole log draws the same actions.
    """

    def __init__(self, config: ExploreControllerConfig | None = None) -> None:
        self.config = config or ExploreControllerConfig()
        self._rng = np.random.default_rng(self.config.seed)
        self._action: int | None = None
        self._changed = False

    def reset(self) -> None:
        self._action = None

    def act(self, features: np.ndarray, stamp_ns: int) -> int:
        rng = self._rng
        change = rng.random() < 1.0 / self.config.mean_hold
        self._changed = self._action is None or change
        if self._changed:
            self._action = int(rng.integers(0, NUM_ACTIONS))
        return self._action

    def explain(self) -> dict:
        return {"module": "explore", "decided": self._changed}
