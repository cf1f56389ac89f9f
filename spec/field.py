"""Field, goal, ball and robot geometry, speeds and colours: defined once, used everywhere.

Frame: the field's centre is the origin, x points at the goal the learner attacks, y to the
left, z up. Units are metres, radians, seconds. Headings are measured from +x,
counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# --- field -------------------------------------------------------------------------------
FIELD_LENGTH_M = 6.0  #: along x, wall to wall
FIELD_WIDTH_M = 4.0  #: along y, wall to wall
HALF_LENGTH_M = FIELD_LENGTH_M / 2
HALF_WIDTH_M = FIELD_WIDTH_M / 2
WALL_HEIGHT_M = 0.40
WALL_THICKNESS_M = 0.05

# --- goal (in the wall at x = +HALF_LENGTH_M) ----------------------------------------------
GOAL_WIDTH_M = 1.5  #: mouth, along y
GOAL_HEIGHT_M = 0.30  #: mouth, along z (the wall continues above it)
GOAL_DEPTH_M = 0.40  #: behind the goal line
GOAL_LINE_X_M = HALF_LENGTH_M
GOAL_HALF_WIDTH_M = GOAL_WIDTH_M / 2

# --- ball --------------------------------------------------------------------------------
BALL_RADIUS_M = 0.10
BALL_MASS_KG = 0.20

# --- robots (learner and goalkeeper share one URDF) ---------------------------------------
ROBOT_LENGTH_M = 0.40  #: chassis box along the heading; the front face is a flat bumper
ROBOT_WIDTH_M = 0.30
ROBOT_HEIGHT_M = 0.15  #: chassis box height
ROBOT_CLEARANCE_M = 0.03  #: ground to the chassis box's underside
ROBOT_MASS_KG = 4.0
WHEELBASE_M = 0.30  #: front axle to rear axle
TRACK_M = 0.26  #: left wheel to right wheel
WHEEL_RADIUS_M = 0.05
WHEEL_WIDTH_M = 0.03
VMAX_MPS = 0.5  #: top speed of both robots; the keeper runs at speed_fraction * VMAX_MPS
MAX_STEER_RAD = math.radians(30.0)  #: the learner's steering angle for phi = +-1
MODULE_STEER_LIMIT_RAD = math.pi / 2  #: what a steering joint can reach (keeper crabs)
STEER_RATE_RPS = 6.0  #: steering motor rate limit (both simulators slew the modules at it)
#: The learner's ball pocket: two guides at the chassis' front corners, flush with its sides,
#: from the front bumper face forward, from the chassis' underside up (the keeper has none).
#: Inner width ROBOT_WIDTH_M - 2 * POCKET_GUIDE_THICKNESS_M = 0.26 m for a 0.20 m ball.
POCKET_GUIDE_LENGTH_M = 0.10  #: along the heading, forward of the bumper face
POCKET_GUIDE_THICKNESS_M = 0.02  #: across the heading
#: Up to 0.11 m above the ground: above the ball's centre (0.10 m, where it touches them) and
#: below the camera's line of sight over the bumper's top edge, so that the camera does not
#: see them. Full-height guides (0.15 m) showed at the image's bottom corners and hid the
#: goal's and the keeper's lower corners there (closed loop in pybullet: the goal's
#: bottom-left y off by 0.67 on average over three trials).
POCKET_GUIDE_HEIGHT_M = 0.08
#: Wheel-module positions in the robot frame (x forward, y left), MODULE_NAMES order.
MODULE_POSITIONS_M: tuple[tuple[float, float], ...] = (
    (+WHEELBASE_M / 2, +TRACK_M / 2),
    (+WHEELBASE_M / 2, -TRACK_M / 2),
    (-WHEELBASE_M / 2, +TRACK_M / 2),
    (-WHEELBASE_M / 2, -TRACK_M / 2),
)

# --- timing ------------------------------------------------------------------------------
CONTROL_PERIOD_S = 0.1  #: one learning step / policy decision (the loop may run faster)
TRIAL_TIMEOUT_S = 30.0  #: a trial ends after this long
PHYSICS_STEP_S = 1.0 / 240.0  #: pybullet's internal step

# --- colours (RGB 0..1, as pybullet wants them) --------------------------------------------
#: Hues are far apart so that HSV thresholds separate them under noise and lighting changes.
COLOR_FIELD = (0.10, 0.45, 0.12)
COLOR_WALL = (0.92, 0.92, 0.92)
COLOR_GOAL = (0.95, 0.85, 0.05)  #: yellow
COLOR_BALL = (1.00, 0.40, 0.00)  #: orange
COLOR_LEARNER = (0.10, 0.25, 0.90)  #: blue
COLOR_KEEPER = (0.85, 0.10, 0.75)  #: magenta
COLOR_WHEEL = (0.08, 0.08, 0.08)


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A planar pose: position (m) and heading (rad, from +x, counter-clockwise)."""

    x: float
    y: float
    yaw: float


def goal_mouth_corners() -> tuple[tuple[float, float, float], ...]:
    """The goal mouth's four corners in world coordinates, in the feature order
    top-left, top-right, bottom-right, bottom-left as seen from the field (looking at +x,
    left is +y)."""
    x, h, w = GOAL_LINE_X_M, GOAL_HEIGHT_M, GOAL_HALF_WIDTH_M
    return ((x, +w, h), (x, -w, h), (x, -w, 0.0), (x, +w, 0.0))


def robot_box_corners() -> tuple[tuple[float, float, float], ...]:
    """The chassis box's 8 corners in the robot frame (origin on the ground under its centre)."""
    lx, ly = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2
    z0, z1 = ROBOT_CLEARANCE_M, ROBOT_CLEARANCE_M + ROBOT_HEIGHT_M
    return tuple((sx * lx, sy * ly, z) for z in (z0, z1) for sx in (1, -1) for sy in (1, -1))
