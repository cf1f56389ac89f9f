"""The pybullet world: field, walls, recessed goal, ball, learner and goalkeeper.

Geometry, colours and timing come from :mod:`spec.field`; start poses and events from
:mod:`sim.rules`; the keeper's behaviour from :mod:`sim.keeper`; the robots from the one URDF
of :mod:`sim.urdf`.

Decisions (the fast simulator is checked against this world, so motion is simple):

* **Drive model: joints under motor control, base driven from joint odometry.** Steering
  joints run ``POSITION_CONTROL`` (force limit :data:`STEER_FORCE_NM`, rate limit
  :data:`STEER_RATE_RPS`), wheel joints ``VELOCITY_CONTROL`` (target = rim speed /
  ``WHEEL_RADIUS_M``, force limit :data:`WHEEL_FORCE_NM`). Wheel-ground traction of four
  independently steered wheels tracks the kinematics on flat ground with the action held
  (``drive_model="traction"``, within mm over 2 s), but not when the action changes often,
  as a learner's does: the modules disagree while they steer and the wheels scrub (measured:
  random actions held 0.25 s for 5 s, the chassis ended 0.26 m and 0.5 rad from its
  joint odometry). So by default (``drive_model="odometry"``) the wheels touch the
  ground without friction (they carry the weight only) and before every physics step the
  chassis gets the planar twist that the *measured* joint states imply
  (:func:`spec.kinematics.modules_to_twist`, applied with ``resetBaseVelocity``). The base stays
  a dynamic body: it pushes the ball, is stopped by walls and by the other robot, and its
  contacts are real. Motion therefore follows ``spec.kinematics.action_to_twist`` once the
  steering has settled (a steering change takes about ``MAX_STEER_RAD / STEER_RATE_RPS``).
* **Goal.** The mouth (``GOAL_WIDTH_M x GOAL_HEIGHT_M``) is an opening in the wall at
  ``x = +GOAL_LINE_X_M``; the wall continues above it. The interior (back, sides, ceiling and
  a floor plate) is ``COLOR_GOAL``, and the plates' inner faces lie exactly on the mouth's
  edges, so seen from the field the yellow region is the mouth quad (to within
  ``GOAL_PLATE_M / 2``).
* **Ball pocket** (optional, off by default). With ``WorldConfig.learner_pocket`` the learner
  loads ``sim/data/learner4ws.urdf``: two guide links fixed at the chassis' front corners
  (the keeper has none). Their
  ball contact is the bumper's (``CHASSIS_FRICTION``, restitution 0); they are coloured
  ``COLOR_WHEEL``; they are low enough (:data:`spec.field.POCKET_GUIDE_HEIGHT_M`) for the
  learner's camera not to see them over its bumper.
  Contacts of a guide with the keeper's chassis are collisions, as the chassis' are.
* **The robots' bodies are their chassis boxes (and the learner's guides).** A wheel's
  collision shape is a sphere of the wheel's radius (it rolls smoothly whatever its
  steering), so it reaches ``WHEEL_RADIUS_M - (ROBOT_WIDTH_M - TRACK_M) / 2`` = 3 cm past
  the chassis' sides, where a straight wheel, 3 cm wide, stays inside them. The spheres
  collide with the ground, the walls and the ball, but not with the other robot (a
  collision filter per pair of links). Without the filter they held the chassis 3 cm
  apart (6 cm side to side): the robots pushed each other through their wheels without
  their bodies ever touching, and the collision event, which counts the bodies, missed
  those contacts. Replayed open loop here, of 28 fast-simulator trials of a learned policy
  that had a collision, 13 had one in this world without the filter and 19 with it (the
  others lost the keeper's path before the contact).
* **Events** are checked after every physics step, in :mod:`sim.rules` precedence: ``goal``,
  ``ball_out`` (terminal), ``collision`` (pybullet contact points between the learner's
  chassis or guides and the keeper's chassis, counted once on entering a contact, which
  lasts while they stay within ``CONTACT_MARGIN_M``, as in the fast simulator; the
  contact is kept in :attr:`PybulletWorld.collisions`),
  ``timeout`` at ``TRIAL_TIMEOUT_S`` (terminal). A terminal event is reported once;
  :attr:`PybulletWorld.done` then stays true until the next :meth:`PybulletWorld.reset`.
* **Determinism.** :meth:`reset` rebuilds the simulation (``resetSimulation``), so a trial
  depends only on its start and the commands, not on earlier trials; starts come from the
  world's own ``numpy`` generator seeded with ``WorldConfig.seed``.
* **Rendering**: TinyRenderer, no shadows, mostly ambient light, so colours are stable.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from sim.camera import DEFAULT_CAMERA, CameraModel
from sim.keeper import (
    GUARD_X_MAX_M,
    KEEPER_YAW_RAD,
    keeper_rule_edges,
    keeper_step_velocity,
    world_to_body,
)
from sim.rules import CONTACT_MARGIN_M, EVENT_BALL_OUT, EVENT_GOAL, ball_event, sample_starts
from sim.urdf import (
    CHASSIS_CENTRE_Z_M,
    GUIDE_NAMES,
    LEARNER_URDF_PATH,
    URDF_MODULE_NAMES,
    URDF_PATH,
)
from spec.field import (
    BALL_MASS_KG,
    BALL_RADIUS_M,
    COLOR_BALL,
    COLOR_FIELD,
    COLOR_GOAL,
    COLOR_KEEPER,
    COLOR_LEARNER,
    COLOR_WALL,
    COLOR_WHEEL,
    GOAL_DEPTH_M,
    GOAL_HALF_WIDTH_M,
    GOAL_HEIGHT_M,
    GOAL_LINE_X_M,
    HALF_LENGTH_M,
    HALF_WIDTH_M,
    MODULE_STEER_LIMIT_RAD,
    PHYSICS_STEP_S,
    STEER_RATE_RPS,
    TRIAL_TIMEOUT_S,
    VMAX_MPS,
    WALL_HEIGHT_M,
    WALL_THICKNESS_M,
    WHEEL_RADIUS_M,
)
from spec.kinematics import modules_to_twist, twist_to_modules

# --- drive motors ----------------------------------------------------------------------------
STEER_FORCE_NM = 5.0  #: steering motor torque limit
WHEEL_FORCE_NM = 2.0  #: wheel motor torque limit
# --- contact materials (bullet multiplies the two bodies' friction coefficients) ---------------
GROUND_FRICTION = 0.8
WHEEL_FRICTION = 1.0  #: wheel tyres (drive_model "traction"); x GROUND_FRICTION at the contact
BALL_LATERAL_FRICTION = 0.5
BALL_ROLLING_FRICTION = 0.0015  #: rolling resistance (bullet units: m); a kicked ball slows down
BALL_SPINNING_FRICTION = 0.001
BALL_RESTITUTION = 0.5
BALL_LINEAR_DAMPING = 0.05
BALL_ANGULAR_DAMPING = 0.05
CHASSIS_FRICTION = 0.3  #: bumper on ball: low, so a push sends the ball straight on
WALL_RESTITUTION = 0.5
# --- rendering -------------------------------------------------------------------------------
LIGHT_AMBIENT = 0.9
LIGHT_DIFFUSE = 0.1
LIGHT_SPECULAR = 0.0
GOAL_PLATE_M = 0.004  #: thickness of the goal's plates

ROBOTS = ("learner", "keeper")
DRIVE_MODELS = ("traction", "odometry")
_MODULE_COUNT = len(URDF_MODULE_NAMES)
#: pybullet link indices of the learner's pocket guides (after the 2 links per module)
_GUIDE_LINKS = tuple(2 * _MODULE_COUNT + k for k in range(len(GUIDE_NAMES)))


class SimError(RuntimeError):
    """The simulator could not do what was asked (e.g. a GUI without a display)."""


@dataclass(frozen=True, slots=True)
class WorldConfig:
    """Settings of :class:`PybulletWorld`.

    Attributes:
        keeper_speed: the keeper's speed as a fraction of ``VMAX_MPS`` (0..1).
        seed: seed of the start-pose generator.
        difficulty: start distribution of :func:`sim.rules.sample_starts` (0..1).
        physics_step_s: pybullet's internal step.
        trial_timeout_s: a trial ends with ``timeout`` after this long.
        keeper_update_steps: the keeper's behaviour recomputes its command every this many
            physics steps (4 = 60 Hz at the default step).
        drive_model: ``"traction"`` (wheels move the chassis through ground friction) or
            ``"odometry"`` (frictionless wheels, the chassis gets the twist of the measured
            joint states); see the module docstring.
        learner_pocket: the learner carries its ball-pocket guides (``sim/data/learner4ws.urdf``;
            the fast simulator's ``FastSim(pocket=...)``); ``False`` (default, see
            :mod:`sim.fastsim` for why): the flat bumper alone.
        keeper_rule: how the keeper chases the ball (:data:`sim.keeper.KEEPER_RULES`; the
            fast simulator's ``FastSim(keeper=...)``).
    """

    keeper_speed: float = 0.0
    seed: int = 0
    difficulty: float = 1.0
    physics_step_s: float = PHYSICS_STEP_S
    trial_timeout_s: float = TRIAL_TIMEOUT_S
    keeper_update_steps: int = 4
    drive_model: str = "odometry"
    learner_pocket: bool = False
    keeper_rule: str = "box"

    def __post_init__(self) -> None:
        keeper_rule_edges(self.keeper_rule)  # an unknown rule: a ValueError naming the valid ones
        if not 0.0 <= self.keeper_speed <= 1.0:
            raise ValueError(
                f"keeper_speed is a fraction of vmax in [0, 1], got {self.keeper_speed}")
        if not 0.0 <= self.difficulty <= 1.0:
            raise ValueError(f"difficulty must be in [0, 1], got {self.difficulty}")
        if not 0.0 < self.physics_step_s <= 0.02:
            raise ValueError(f"physics_step_s must be in (0, 0.02] s, got {self.physics_step_s}")
        if self.drive_model not in DRIVE_MODELS:
            raise ValueError(f"drive_model must be one of {', '.join(DRIVE_MODELS)}, "
                             f"got {self.drive_model!r}")
        if self.keeper_update_steps < 1:
            raise ValueError(f"keeper_update_steps must be >= 1, got {self.keeper_update_steps}")
        if not self.trial_timeout_s > 0:
            raise ValueError(f"trial_timeout_s must be positive, got {self.trial_timeout_s}")


#: the ball's render mesh: segments around and from pole to pole (see ``_build_ball``)
BALL_MESH_SEGMENTS = (48, 24)


def _uv_sphere(n_around: int, n_down: int) -> tuple[list, list]:
    """A unit UV sphere: vertices (also its outward normals) and triangle indices."""
    verts = [[math.sin(math.pi * j / n_down) * math.cos(2 * math.pi * i / n_around),
              math.sin(math.pi * j / n_down) * math.sin(2 * math.pi * i / n_around),
              math.cos(math.pi * j / n_down)]
             for j in range(n_down + 1) for i in range(n_around)]
    tris = []
    for j in range(n_down):
        for i in range(n_around):
            a, b = j * n_around + i, j * n_around + (i + 1) % n_around
            c, d = b + n_around, a + n_around
            tris += [a, d, c, a, c, b]
    return verts, tris


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _quat_yaw(q) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class _Client:
    """pybullet bound to one physics client: ``self._p.stepSimulation()`` etc.

    Like ``pybullet_utils.bullet_client.BulletClient``, but each bound function is cached on
    first use, which takes the per-call lookup cost out of the physics loop.
    """

    def __init__(self, pb, cid: int) -> None:
        self._pb = pb
        self._cid = cid

    def __getattr__(self, name: str):
        attr = getattr(self._pb, name)
        if callable(attr):
            attr = functools.partial(attr, physicsClientId=self._cid)
        self.__dict__[name] = attr
        return attr


class PybulletWorld:
    """The soccer field in pybullet (DIRECT, or GUI with ``gui=True``).

    Who steps: only :meth:`step` advances physics (and the simulated clock :attr:`time_ns`);
    nothing else does. The HAL's ``SimClock.sleep_until`` calls it.

    Args:
        config: world settings; defaults to ``WorldConfig()``.
        gui: open pybullet's GUI (needs a display).
    """

    def __init__(self, config: WorldConfig | None = None, gui: bool = False) -> None:
        import pybullet

        self.config = config or WorldConfig()
        mode = "GUI" if gui else "DIRECT"
        if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            # pybullet's GUI calls exit() when it cannot reach an X server; refuse first.
            raise SimError("the pybullet GUI needs a display (DISPLAY is not set); "
                           "run without --gui")
        try:
            cid = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        except Exception as err:  # pybullet raises a bare error when GUI has no display
            raise SimError(f"cannot open the pybullet {mode} client: {err}; "
                           "run without --gui on a machine without a display") from err
        if cid < 0:
            raise SimError(f"cannot open the pybullet {mode} client; "
                           "run without --gui on a machine without a display")
        self._p = _Client(pybullet, cid)
        self._odometry_drive = self.config.drive_model == "odometry"
        self.gui = gui
        self._closed = False
        self._rng = np.random.default_rng(self.config.seed)
        self._build()
        self.place(learner=(0.0, 0.0, 0.0), ball=(1.0, 0.0), keeper=(GUARD_X_MAX_M, 0.0,
                                                                      KEEPER_YAW_RAD))

    # --- construction ---------------------------------------------------------------------
    def _build(self) -> None:
        p = self._p
        p.resetSimulation()
        p.setGravity(0, 0, -9.81)
        p.setPhysicsEngineParameter(fixedTimeStep=self.config.physics_step_s,
                                    deterministicOverlappingPairs=1)
        self._steps = 0
        self._trial_start_step = 0
        self.done = False
        self.outcome: str | None = None
        self.outcome_time_ns: int | None = None
        self.collisions: list[dict] = []
        self.event_log: list[tuple[int, str]] = []
        self._touching = False
        self._build_field()
        self._ball = self._build_ball()
        pocket = self.config.learner_pocket
        self._bodies = {"learner": self._load_robot(COLOR_LEARNER, pocket),
                        "keeper": self._load_robot(COLOR_KEEPER, False)}
        #: the learner's links that make a collision with the keeper: chassis and guides
        self._learner_contact_links = (-1, *(_GUIDE_LINKS if pocket else ()))
        self._wheels_clear_of_the_other_robot()
        self._targets = {r: (np.zeros(_MODULE_COUNT), np.zeros(_MODULE_COUNT)) for r in ROBOTS}
        for r in ROBOTS:
            self.apply_module_command(r, np.zeros(_MODULE_COUNT), np.zeros(_MODULE_COUNT))

    def _wheels_clear_of_the_other_robot(self) -> None:
        """No contact between a robot's wheel spheres and any link of the other robot (the
        robots' bodies are their boxes; see the module docstring)."""
        p = self._p
        pairs = ((self._bodies["learner"], self._bodies["keeper"]),
                 (self._bodies["keeper"], self._bodies["learner"]))
        for body, other in pairs:
            for i in range(_MODULE_COUNT):
                for link in range(-1, p.getNumJoints(other)):
                    p.setCollisionFilterPair(body, other, self._wheel_joint(i), link, 0)

    def _static_box(self, half, centre, rgb, restitution: float = 0.0,
                    friction: float = 0.5) -> int:
        p = self._p
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(*rgb, 1.0))
        body = p.createMultiBody(0, col, vis, basePosition=centre)
        p.changeDynamics(body, -1, restitution=restitution, lateralFriction=friction)
        return body

    def _build_field(self) -> None:
        hl, hw, t, h = HALF_LENGTH_M, HALF_WIDTH_M, WALL_THICKNESS_M, WALL_HEIGHT_M
        gx, gw, gh, gd, gp = GOAL_LINE_X_M, GOAL_HALF_WIDTH_M, GOAL_HEIGHT_M, GOAL_DEPTH_M, \
            GOAL_PLATE_M
        # Field floor (top face at z = 0), up to the goal line.
        self._static_box((hl + t / 2 + t / 2, hw + t, 0.05), (-t / 2, 0, -0.05), COLOR_FIELD,
                         friction=GROUND_FRICTION)
        wall = {"rgb": COLOR_WALL, "restitution": WALL_RESTITUTION}
        # Side walls (y = +-hw) and the own-goal end wall (x = -hl); inner faces on the lines.
        for sy in (1, -1):
            self._static_box((hl + t, t / 2, h / 2), (0, sy * (hw + t / 2), h / 2), **wall)
        self._static_box((t / 2, hw, h / 2), (-hl - t / 2, 0, h / 2), **wall)
        # Goal end wall: two pieces beside the mouth and one above it. They stop GOAL_PLATE/2
        # short of the mouth so the goal plates (not the wall) line the opening.
        side_len = hw - gw - gp / 2
        for sy in (1, -1):
            cy = sy * (gw + gp / 2 + side_len / 2)
            self._static_box((t / 2, side_len / 2, h / 2), (gx + t / 2, cy, h / 2), **wall)
        top_h = h - gh - gp / 2
        self._static_box((t / 2, gw + gp, top_h / 2), (gx + t / 2, 0, h - top_h / 2), **wall)
        # Goal interior: floor plate, side plates, ceiling, back; inner faces on the mouth edges.
        goal = {"rgb": COLOR_GOAL, "restitution": WALL_RESTITUTION}
        self._static_box((gd / 2, gw + gp, 0.05), (gx + gd / 2, 0, -0.05), COLOR_GOAL,
                         friction=GROUND_FRICTION)
        for sy in (1, -1):
            self._static_box((gd / 2, gp / 2, gh / 2), (gx + gd / 2, sy * (gw + gp / 2), gh / 2),
                             **goal)
        self._static_box((gd / 2, gw + gp, gp / 2), (gx + gd / 2, 0, gh + gp / 2), **goal)
        self._static_box((gp / 2, gw + gp, gh / 2 + gp / 2), (gx + gd + gp / 2, 0, gh / 2 + gp / 2),
                         **goal)

    def _build_ball(self) -> int:
        p = self._p
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=BALL_RADIUS_M)
        # Rendered as a fine UV sphere, not GEOM_SPHERE: TinyRenderer draws GEOM_SPHERE as a
        # coarse polyhedron whose outline lies inside the true silhouette, so perception saw a
        # close ball too small and too high (at the bumper: area 0.273 against the analytic
        # 0.320, y 0.42 against 0.51). With this mesh the error is below 0.003 at every range;
        # the render time is unchanged (21 ms at 320x240). The collision shape stays a sphere.
        verts, tris = _uv_sphere(*BALL_MESH_SEGMENTS)
        vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=tris, normals=verts,
                                  meshScale=[BALL_RADIUS_M] * 3, rgbaColor=(*COLOR_BALL, 1))
        body = p.createMultiBody(BALL_MASS_KG, col, vis, basePosition=(1, 0, BALL_RADIUS_M))
        p.changeDynamics(body, -1, lateralFriction=BALL_LATERAL_FRICTION,
                         rollingFriction=BALL_ROLLING_FRICTION,
                         spinningFriction=BALL_SPINNING_FRICTION, restitution=BALL_RESTITUTION,
                         linearDamping=BALL_LINEAR_DAMPING, angularDamping=BALL_ANGULAR_DAMPING)
        return body

    def _load_robot(self, rgb, pocket: bool) -> int:
        p = self._p
        urdf = LEARNER_URDF_PATH if pocket else URDF_PATH
        body = p.loadURDF(str(urdf), basePosition=(0, 0, CHASSIS_CENTRE_Z_M))
        p.changeVisualShape(body, -1, rgbaColor=(*rgb, 1.0))
        p.changeDynamics(body, -1, lateralFriction=CHASSIS_FRICTION, restitution=0.0)
        for j in range(p.getNumJoints(body)):
            p.changeVisualShape(body, j, rgbaColor=(*COLOR_WHEEL, 1.0))
            if j in _GUIDE_LINKS:  # a pocket guide: ball contact as the bumper's
                p.changeDynamics(body, j, lateralFriction=CHASSIS_FRICTION, restitution=0.0)
                continue
            # "odometry": wheels carry the weight only, the base is driven from the joints.
            grip = WHEEL_FRICTION if self.config.drive_model == "traction" else 0.0
            p.changeDynamics(body, j, lateralFriction=grip, rollingFriction=0.0,
                             spinningFriction=0.0)
        return body

    # --- joints ---------------------------------------------------------------------------
    @staticmethod
    def _steer_joint(i: int) -> int:
        return 2 * i

    @staticmethod
    def _wheel_joint(i: int) -> int:
        return 2 * i + 1

    def _body(self, robot: str) -> int:
        try:
            return self._bodies[robot]
        except KeyError:
            raise ValueError(
                f"unknown robot {robot!r}; valid robots: {', '.join(ROBOTS)}") from None

    def apply_module_command(self, robot: str, speed_mps, steer_rad) -> None:
        """Set the joint motor targets of one robot's four wheel modules.

        Args:
            robot: ``"learner"`` or ``"keeper"``.
            speed_mps: rim speed per module, shape (4,), m/s (not clipped here: the HAL
                drive clips to its limits).
            steer_rad: steering angle per module, shape (4,), rad; clipped to the joint limit
                ``+-MODULE_STEER_LIMIT_RAD``.

        Raises:
            ValueError: unknown robot, wrong shape or a non-finite value.
        """
        body = self._body(robot)
        speed = np.asarray(speed_mps, dtype=float).reshape(-1)
        steer = np.asarray(steer_rad, dtype=float).reshape(-1)
        if speed.shape != (_MODULE_COUNT,) or steer.shape != (_MODULE_COUNT,):
            raise ValueError(f"need 4 module speeds and 4 steering angles, got shapes "
                             f"{np.shape(speed_mps)} and {np.shape(steer_rad)}")
        if not (np.all(np.isfinite(speed)) and np.all(np.isfinite(steer))):
            raise ValueError(f"module command holds NaN/inf: speed={speed}, steer={steer}")
        steer = np.clip(steer, -MODULE_STEER_LIMIT_RAD, MODULE_STEER_LIMIT_RAD)
        p = self._p
        for i in range(_MODULE_COUNT):
            p.setJointMotorControl2(body, self._steer_joint(i), p.POSITION_CONTROL,
                                    targetPosition=float(steer[i]), force=STEER_FORCE_NM,
                                    maxVelocity=STEER_RATE_RPS)
            p.setJointMotorControl2(body, self._wheel_joint(i), p.VELOCITY_CONTROL,
                                    targetVelocity=float(speed[i]) / WHEEL_RADIUS_M,
                                    force=WHEEL_FORCE_NM)
        self._targets[robot] = (speed, steer)

    def module_targets(self, robot: str) -> tuple[np.ndarray, np.ndarray]:
        """The last commanded ``(speed_mps, steer_rad)`` of ``robot``, each shape (4,)."""
        self._body(robot)
        s, a = self._targets[robot]
        return s.copy(), a.copy()

    def module_states(self, robot: str) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(speed_mps, steer_rad)`` per module from the joints, each shape (4,)."""
        states = self._p.getJointStates(self._body(robot), range(2 * _MODULE_COUNT))
        steer = np.array([states[2 * i][0] for i in range(_MODULE_COUNT)])
        speed = np.array([states[2 * i + 1][1] for i in range(_MODULE_COUNT)]) * WHEEL_RADIUS_M
        return speed, steer

    # --- poses ------------------------------------------------------------------------------
    def place(self, learner=None, ball=None, keeper=None) -> None:
        """Teleport bodies and zero their velocities (None leaves a body where it is).

        Args:
            learner, keeper: ``(x, y, yaw)`` in m, m, rad.
            ball: ``(x, y)`` in m (the ball rests on the ground).
        """
        p = self._p
        for robot, pose in (("learner", learner), ("keeper", keeper)):
            if pose is None:
                continue
            x, y, yaw = (float(v) for v in pose)
            body = self._bodies[robot]
            p.resetBasePositionAndOrientation(body, (x, y, CHASSIS_CENTRE_Z_M), _yaw_quat(yaw))
            p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0))
            _, steer = self._targets[robot]
            for i in range(_MODULE_COUNT):
                p.resetJointState(body, self._steer_joint(i), float(steer[i]), 0.0)
                p.resetJointState(body, self._wheel_joint(i), 0.0, 0.0)
            self.apply_module_command(robot, np.zeros(_MODULE_COUNT), steer)
        if ball is not None:
            bx, by = (float(v) for v in ball)
            p.resetBasePositionAndOrientation(self._ball, (bx, by, BALL_RADIUS_M), (0, 0, 0, 1))
            p.resetBaseVelocity(self._ball, (0, 0, 0), (0, 0, 0))
        self._touching = False  # a contact starts afresh where the bodies were placed
        self._touching = self._robots_touch()

    def poses(self) -> dict[str, tuple[float, ...]]:
        """``learner=(x, y, yaw)``, ``keeper=(x, y, yaw)``, ``ball=(x, y)`` in m and rad."""
        p = self._p
        out: dict[str, tuple[float, ...]] = {}
        for robot in ROBOTS:
            pos, q = p.getBasePositionAndOrientation(self._bodies[robot])
            out[robot] = (pos[0], pos[1], _quat_yaw(q))
        pos, _ = p.getBasePositionAndOrientation(self._ball)
        out["ball"] = (pos[0], pos[1])
        return out

    def ball_velocity(self) -> tuple[float, float]:
        """The ball's planar velocity ``(vx, vy)``, m/s."""
        v, _ = self._p.getBaseVelocity(self._ball)
        return v[0], v[1]

    # --- trials -----------------------------------------------------------------------------
    def sample_start(self) -> dict[str, float]:
        """One start from the world's seeded generator (keys of ``sim.rules.Starts``)."""
        return sample_starts(self._rng, 1, self.config.difficulty,
                             pocket=self.config.learner_pocket).row(0)

    def reset(self, start: dict | None = None) -> dict:
        """Start a trial: rebuild the simulation and place everything at ``start``.

        Args:
            start: a ``sim.rules.Starts.row(i)`` dict; None samples one from the world's rng.

        Returns:
            The start used.
        """
        start = dict(self.sample_start() if start is None else start)
        try:
            learner = (start["learner_x"], start["learner_y"], start["learner_yaw"])
            ball = (start["ball_x"], start["ball_y"])
            keeper = (start["keeper_x"], start["keeper_y"], start["keeper_yaw"])
        except KeyError as err:
            raise ValueError(f"start is missing {err}; pass a sim.rules.Starts.row(i)") from err
        self._build()
        self.place(learner=learner, ball=ball, keeper=keeper)
        return start

    @property
    def time_ns(self) -> int:
        """Simulated time since the world was built or reset, integer ns."""
        return round(self._steps * self.config.physics_step_s * 1e9)

    @property
    def trial_time_s(self) -> float:
        return (self._steps - self._trial_start_step) * self.config.physics_step_s

    def touching(self, a: str, b: str) -> bool:
        """Whether bodies ``a`` and ``b`` (``"learner"``, ``"keeper"``, ``"ball"``) touch now."""
        ids = {**self._bodies, "ball": self._ball}
        for name in (a, b):
            if name not in ids:
                raise ValueError(f"unknown body {name!r}; valid: {', '.join(sorted(ids))}")
        return bool(self._p.getContactPoints(ids[a], ids[b]))

    def _robots_touch(self) -> bool:
        """The robots are in contact (:mod:`sim.rules`): the learner's chassis or a pocket
        guide touches the keeper's chassis (the wheels do not meet the other robot), or they
        were in contact and are still within ``CONTACT_MARGIN_M`` of each other."""
        lrn, kpr, p = self._bodies["learner"], self._bodies["keeper"], self._p
        if any(p.getContactPoints(lrn, kpr, link, -1) for link in self._learner_contact_links):
            return True
        return self._touching and any(p.getClosestPoints(lrn, kpr, CONTACT_MARGIN_M, link, -1)
                                      for link in self._learner_contact_links)

    def _keeper_behaviour(self) -> None:
        kx, ky, kyaw = self._pose("keeper")
        bx, by, _ = self._p.getBasePositionAndOrientation(self._ball)[0]
        vmax = min(max(float(self.config.keeper_speed), 0.0), 1.0) * VMAX_MPS
        vxw, vyw = keeper_step_velocity(kx, ky, bx, by, vmax,
                                        *keeper_rule_edges(self.config.keeper_rule))
        vx, vy = world_to_body(vxw, vyw, kyaw)
        speed, steer = twist_to_modules(vx, vy, 0.0, hold_steer_rad=self._targets["keeper"][1])
        self.apply_module_command("keeper", speed, steer)

    def _pose(self, robot: str) -> tuple[float, float, float]:
        pos, q = self._p.getBasePositionAndOrientation(self._bodies[robot])
        return pos[0], pos[1], _quat_yaw(q)

    def _drive_base(self, robot: str) -> None:
        body = self._bodies[robot]
        speed, steer = self.module_states(robot)
        vx, vy, omega = modules_to_twist(speed, steer)
        _, _, yaw = self._pose(robot)
        c, s = math.cos(yaw), math.sin(yaw)
        lin, ang = self._p.getBaseVelocity(body)
        self._p.resetBaseVelocity(body, (c * vx - s * vy, s * vx + c * vy, lin[2]),
                                  (ang[0], ang[1], float(omega)))

    def _check_events(self) -> list[str]:
        events = []
        bx, by, _ = self._p.getBasePositionAndOrientation(self._ball)[0]
        ev = int(ball_event(bx, by))
        touching = self._robots_touch()
        if touching and not self._touching:
            pts = self._p.getContactPoints(self._bodies["learner"], self._bodies["keeper"])
            pt = pts[0]
            self.collisions.append({"time_ns": self.time_ns, "position": tuple(pt[5]),
                                    "normal": tuple(pt[7]), "points": len(pts)})
            events.append("collision")
        self._touching = touching
        if not self.done:
            if ev == EVENT_GOAL:
                events.insert(0, "goal")
            elif ev == EVENT_BALL_OUT:
                events.insert(0, "ball_out")
            elif self.trial_time_s >= self.config.trial_timeout_s - 1e-9:
                events.append("timeout")
            terminal = [e for e in events if e != "collision"]
            if terminal:
                self.done, self.outcome, self.outcome_time_ns = True, terminal[0], self.time_ns
        return events

    def step(self, seconds: float) -> list[str]:
        """Advance physics by ``seconds`` (rounded to whole physics steps, at least one).

        The bases' odometry drive is applied before every physics step, the keeper's
        behaviour every ``keeper_update_steps`` steps. Returns the events seen, in order
        (see the module docstring).
        """
        if not (seconds >= 0 and math.isfinite(seconds)):
            raise ValueError(f"step() needs a finite, non-negative duration, got {seconds}")
        n = max(1, round(seconds / self.config.physics_step_s))
        events: list[str] = []
        every = self.config.keeper_update_steps
        for _ in range(n):
            if self._steps % every == 0:
                self._keeper_behaviour()
            if self._odometry_drive:
                self._drive_base("learner")
                self._drive_base("keeper")
            self._p.stepSimulation()
            self._steps += 1
            new = self._check_events()
            for e in new:
                self.event_log.append((self.time_ns, e))
            events.extend(new)
        return events

    # --- camera -----------------------------------------------------------------------------
    def render(self, camera: CameraModel = DEFAULT_CAMERA) -> np.ndarray:
        """Render the learner's camera view with the TinyRenderer.

        Returns:
            RGB image, ``uint8``, shape (camera.height, camera.width, 3).
        """
        p = self._p
        x, y, yaw = self._pose("learner")
        _, _, rgba, _, _ = p.getCameraImage(
            camera.width, camera.height, viewMatrix=camera.view_matrix(x, y, yaw),
            projectionMatrix=camera.projection_matrix(), renderer=p.ER_TINY_RENDERER,
            shadow=0, lightAmbientCoeff=LIGHT_AMBIENT, lightDiffuseCoeff=LIGHT_DIFFUSE,
            lightSpecularCoeff=LIGHT_SPECULAR, lightDirection=(0.3, 0.2, 1.0),
            flags=p.ER_NO_SEGMENTATION_MASK)
        img = np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)
        return np.ascontiguousarray(img[:, :, :3])

    # --- lifecycle --------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect from pybullet (idempotent)."""
        if not self._closed:
            self._closed = True
            try:
                self._p.disconnect()
            except Exception:  # already disconnected (e.g. GUI window closed)
                pass

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> PybulletWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_DEFAULT_WORLD: PybulletWorld | None = None


def default_world() -> PybulletWorld:
    """The one shared world the pybullet HAL backends use when given none (created lazily,
    ``WorldConfig()`` defaults); it lives until :func:`close_default_world`."""
    global _DEFAULT_WORLD
    if _DEFAULT_WORLD is None or _DEFAULT_WORLD.closed:
        _DEFAULT_WORLD = PybulletWorld()
    return _DEFAULT_WORLD


def close_default_world() -> None:
    global _DEFAULT_WORLD
    if _DEFAULT_WORLD is not None:
        _DEFAULT_WORLD.close()
        _DEFAULT_WORLD = None
