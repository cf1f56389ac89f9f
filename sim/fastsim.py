"""A batched numpy simulator of the soccer world, for fast training.

The same world as the pybullet one (:mod:`spec.field` geometry, :mod:`spec.kinematics` motion,
:mod:`sim.keeper` behaviour, :mod:`sim.rules` starts, events and contact test), stepped for
``n`` independent trials at once with plain numpy arrays of shape ``(n,)``. Observations come
only from :func:`sim.projection.project_features` (the analytic camera projection that
perception is checked against), never from anything else, so a learner trained here sees what
the robot will see.

Physics, per sub-step of ``CONTROL_PERIOD_S / substeps`` (decisions, documented because the
pybullet world has to agree with them):

* Learner: a per-trial steering state ``(n, 4)`` slews toward the action's module steering
  angles (:func:`spec.kinematics.action_to_modules`) at ``STEER_RATE_RPS`` (as the pybullet
  world's steering joints do); the body twist is :func:`spec.kinematics.modules_to_twist` of
  the action's module speeds and the steering averaged over the sub-step (exact for the
  linear slew), integrated as a constant-twist arc (:func:`spec.kinematics.integrate_pose`).
  A new trial starts with the wheels straight.
* Keeper: crab mode at its fixed heading, toward the velocity of
  :func:`sim.keeper.keeper_velocity`; its four modules share one steering angle, which also
  slews at ``STEER_RATE_RPS`` toward the velocity's direction (folded into +-90 degrees with
  the wheel speed's sign flipped; held while the keeper stands), and the keeper moves along
  the wheels' current direction, as in the pybullet world.
* Learner's ball pocket (``pocket=True``, off by default, see below;
  :data:`sim.rules.POCKET_GUIDES`): two guides ``POCKET_GUIDE_LENGTH_M`` long,
  ``POCKET_GUIDE_THICKNESS_M`` thick, forward of the
  bumper at the chassis' front corners (inner width 0.26 m for the 0.20 m ball); the keeper
  has none. They are part of the learner's body everywhere: the wall clamp uses the
  footprint chassis + guides (in pybullet the guides hit the walls), they block the keeper
  as the chassis does, the collision test includes them
  (:func:`sim.rules.learner_touches_keeper`: head-on the guides meet the keeper first), a
  ball pinned between a guide and a wall stops the learner as at the bumper, and the ball
  meets them like the chassis (restitution ``BUMPER_RESTITUTION``, no grip). They keep a
  ball in front of the bumper through about 0.5 rad of a full-lock turn (a flat bumper
  loses it sideways at once); a turn held much longer throws it out of the 0.1 m deep
  pocket in both simulators. ``pocket=False`` (the default) is the flat-bumper world,
  unchanged (the paper-faithful default). With the pocket the hand-written feature
  controller scores 80 % from the full starts (flat: 48 %), the discrete state holds 69-71 %
  (flat: 43-46 %), and the paper's learner with the set-up ``configs/profiles/best.toml``
  reaches 64-69 % (experiments/learner/NOTEBOOK.md section 10.8). Agreement with pybullet
  (``bench_sim_agreement --pocket``, 1,000 rollouts, seed 0): events 96.4 % (target 95 %);
  within the pose tolerances: learner 95.2 %, heading 94.5 %, keeper 97.0 %, ball 92.7 %
  (flat: 96-98 % each). Of the 55 rollouts whose heading is out of tolerance, 41 have a
  collision with the keeper (flat: 22 of 37): robot-robot contact is resolved differently
  (pybullet pushes and turns, this simulator blocks); of the 74 whose ball is out, 25 do.
* Robots are clamped inside the walls (their footprint's extent along x and y); the goal
  mouth is a wall for robots (their chassis is taller than the goal's opening is wide open to
  them only in pybullet if it fits; here it never does).
* Robot-robot: the robots' bodies are their chassis boxes (and the learner's guides). When a
  sub-step's new poses overlap, they push each other apart as pybullet's contact impulses
  do in its world, where the drive resets both robots' twists every physics step: for
  each of the learner's rectangles in turn that overlaps the keeper's box, an impulse
  along the axis of least overlap, at the contact point (the incident face clipped to the
  reference face, its ends weighted by depth), separates them. The masses are equal, so a
  centred push moves both by half the overlap (the learner pushes a standing keeper at half
  its speed, as in pybullet, to the millimetre); the keeper keeps its heading (it crabs),
  and the learner turns by its yaw inertia (:func:`sim.urdf.yaw_inertia_kgm2`), so a
  glancing push turns it away as in pybullet (a corner push: 0.22 rad here against
  0.29 rad there after 0.6 s). Where a wall then holds one of them and they overlap again,
  both keep their previous poses (they block each other). Before, robots that met always
  blocked each other, and stayed locked while the learner pushed: in a closed loop of the
  hand-written controller the robots stayed in contact twice as long as in pybullet
  (34.6 against 17.5 control periods a trial) and it scored 30 % against pybullet's 71 %.
  The robots are in contact from the sub-step where their bodies met until they are more
  than ``CONTACT_MARGIN_M`` apart at the end of a control period; the collision *event* is
  raised on entering a contact only (once per contact), as in pybullet. A pass within
  ``CONTACT_MARGIN_M`` that does not touch is no collision: counting it (as the contact
  test at the end of each period did before) inflated a learned policy's collision rate
  by about 45 % against the bodies' touches (8.25 % against 5.6-5.75 % of its trials at
  keeper speed 0.2; 24 physics sub-steps instead of 2 give the same 5.6 %).
* Ball-robot: the ball (a disc of ``BALL_RADIUS_M``) against each robot rectangle (the
  learner's chassis, then its guides, then the keeper's chassis). The ball is
  pushed out along the contact normal, and its velocity relative to the contact point loses its
  approaching normal part (restitution ``BUMPER_RESTITUTION`` for the learner,
  ``KEEPER_RESTITUTION`` for the keeper) and a fraction ``BUMPER_GRIP`` of its tangential part
  (0: the pybullet chassis-ball friction is low, and a gripping bumper sent the ball off
  sideways on turning pushes: -34 degrees against pybullet's -9).
  The learner's front face is a flat bumper: a ball touching it is pushed straight ahead,
  along the robot's heading, which is what makes dribbling and shooting learnable
  (``experiments/learner/NOTEBOOK.md`` section 3). A ball penetrating by less than 1e-9 m is
  not in contact, so that a ball left exactly touching is not decided by rounding (which
  differs between the kernel and the numpy oracle).
* A ball pinned between the learner and a wall stops the learner (it is moved back out of the
  ball), so the bumper cannot squeeze the ball through the wall.
* Ball: rolls with a constant deceleration ``BALL_ROLL_DECEL_MPS2`` (measured in the pybullet
  world, whose rolling friction and damping it stands for); bounces off the walls and
  the goal posts with restitution ``WALL_RESTITUTION``; the goal mouth is open to it.
* Events after each control period, as :mod:`sim.rules`: goal, ball out, timeout end a trial
  (the trial then stays frozen until it is reset); a collision does not.

Implementation: the sub-step physics runs in :func:`sim.fastsim_kernel.physics_step`, one
numba-compiled loop over trials (numba, because the batched numpy version, ``physics="numpy"``,
peaked at ~1.1 M trial-steps/s for the physics alone at batch 8192 after the steering slew was
added, against ~10 M for the kernel; with the camera features, the events
(:func:`sim.fastsim_kernel.step_events`) and the resets the step runs at 2.7-3.5 M
trial-steps/s at batch 8192, one core with the other busy, benchmarks/bench_fastsim.py). The
numpy version stays as the oracle (:mod:`sim.testing.numpy_physics`): a test checks that the
two agree to 1e-9.

What a step costs besides the physics, and what was done about it (each change leaves every
bit as it was; ``tests/sim/test_compiled_paths.py`` and ``tests/learning/test_seeded_runs.py``):
a step projects the features of the trials that ran only (a finished trial's poses are
frozen, so its cached features are what projecting it again gives; an evaluation's last
steps have most of the batch finished); a masked reset projects its trials in place; the
start sampler draws in numpy and computes in :mod:`sim.starts_kernel` (the numpy sampler was
~15 % of a training run: a few trials start at almost every step); and ``copy=False`` hands a
loop the feature buffer itself. The projection is the larger part of the step: ~225 ns a
scene against ~130 ns of physics at keeper speed 0 (one core, CPU time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.camera import DEFAULT_CAMERA, CameraModel
from sim.keeper import keeper_rule_edges
from sim.rules import (
    BOX_REACH_M,
    CHASSIS_RECT,
    CONTACT_MARGIN_M,
    EVENT_GOAL,
    EVENT_TIMEOUT,
    POCKET_GUIDES,
    POCKET_REACH_M,
    Starts,
    sample_starts,
)
from sim.urdf import yaw_inertia_kgm2
from spec.features import FEATURE_DIM
from spec.field import (
    BALL_RADIUS_M,
    CONTROL_PERIOD_S,
    POCKET_GUIDE_LENGTH_M,
    ROBOT_LENGTH_M,
    ROBOT_MASS_KG,
    ROBOT_WIDTH_M,
    STEER_RATE_RPS,
    TRIAL_TIMEOUT_S,
)
from spec.kinematics import ACTION_PHI, ACTION_V, NUM_ACTIONS, action_to_modules

SUBSTEPS = 2  #: physics sub-steps per control period
BALL_ROLL_DECEL_MPS2 = 0.2  #: rolling deceleration of the ball, m/s^2
WALL_RESTITUTION = 0.5
BUMPER_RESTITUTION = 0.1  #: learner's bumper: a push, not a kick
BUMPER_GRIP = 0.0  #: fraction of the tangential slip the bumper removes per contact
KEEPER_RESTITUTION = 0.3
TIMEOUT_STEPS = int(round(TRIAL_TIMEOUT_S / CONTROL_PERIOD_S))
_HL, _HW = ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2
_R = BALL_RADIUS_M


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one control period produced, per trial (all arrays of shape ``(n,)`` but
    ``features`` ``(n, 20)``).

    Attributes:
        features: the learner's camera features after the step, perception's layout
            (ball 0:4, goal 4:15, robot 15:20), from :func:`sim.projection.project_features`
            (None from ``step(..., features=False)``).
        goal, ball_out, timeout: the trial ended this step with that event.
        collision: the robots entered contact this step (once per contact).
        done: the trial has ended (this step or before); it stays frozen until reset.
        steps: control periods elapsed in the trial.
    """

    features: np.ndarray
    goal: np.ndarray
    ball_out: np.ndarray
    timeout: np.ndarray
    collision: np.ndarray
    done: np.ndarray
    steps: np.ndarray

    def events(self, i: int) -> list[str]:
        """Event names of trial ``i`` this step, as the pybullet world reports them."""
        names = ("goal", "collision", "timeout", "ball_out")
        flags = (self.goal, self.collision, self.timeout, self.ball_out)
        return [nm for nm, f in zip(names, flags) if f[i]]


#: Per-action module targets, each ``(NUM_ACTIONS, 4)``: rim speed (m/s), steering (rad).
_MOD_SPEED, _MOD_STEER = action_to_modules(ACTION_V, ACTION_PHI)
#: Other implementations of one physics sub-step, by name: ``step(sim, actions, live) ->
#: overlap``; :mod:`sim.testing.numpy_physics` adds the numpy oracle as ``"numpy"``.
PHYSICS: dict = {}


class FastSim:
    """``n`` trials of the soccer world stepped together.

    Args:
        n: number of trials in the batch.
        keeper_speed: the keeper's speed fraction of ``VMAX_MPS`` (scalar, or per trial
            ``(n,)``); change it with :meth:`set_keeper_speed`.
        seed: seeds the start sampler (``reset`` without starts draws from it).
        camera: the learner's camera model.
        substeps: physics sub-steps per control period.
        difficulty: default start difficulty for :func:`sim.rules.sample_starts`.
        physics: ``"numba"`` (default: :func:`sim.fastsim_kernel.physics_step`, one compiled
            loop over trials) or ``"numpy"`` (the batched-array implementation kept as the
            kernel's oracle in :mod:`sim.testing.numpy_physics`, which registers it in
            :data:`PHYSICS` when imported; several times slower).
        pocket: the learner has its ball-pocket guides; ``False`` (default): the flat
            bumper alone (module docstring says why;
            ``WorldConfig.learner_pocket`` is the pybullet world's switch).

    Typical use::

        sim = FastSim(4096, keeper_speed=0.0, seed=1)
        feats = sim.reset()
        while True:
            res = sim.step(actions)          # actions: int array (n,) in 0..6
            ...
            sim.reset(mask=res.done)         # new starts for the trials that ended
    """

    def __init__(self, n: int, keeper_speed=0.0, seed: int = 0,
                 camera: CameraModel = DEFAULT_CAMERA, substeps: int = SUBSTEPS,
                 difficulty: float = 1.0, physics: str = "numba", pocket: bool = False,
                 keeper: str = "box") -> None:
        if int(n) < 1:
            raise ValueError(f"batch size n must be >= 1, got {n}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if physics != "numba" and physics not in PHYSICS:
            raise ValueError(f"physics must be 'numba' or one of {sorted(PHYSICS)} (the numpy "
                             f"oracle registers 'numpy' when sim.testing.numpy_physics is "
                             f"imported), got {physics!r}")
        self.n = int(n)
        self.physics = physics
        self.pocket = bool(pocket)
        self.keeper = keeper
        #: the keeper's rule as ``(front_x, wait_x)`` (:data:`sim.keeper.KEEPER_RULES`)
        self._keeper_rule = keeper_rule_edges(keeper)
        #: the learner's rectangles (chassis, then the guides), CHASSIS_RECT layout
        self._learner_rects = (CHASSIS_RECT, *POCKET_GUIDES) if self.pocket else (CHASSIS_RECT,)
        self._touch_rects = np.array(self._learner_rects, dtype=float)
        self._fwd = POCKET_GUIDE_LENGTH_M if self.pocket else 0.0
        #: the learner's yaw inertia per mass (m^2): how a push at an arm turns it
        self._gyr2 = yaw_inertia_kgm2(self.pocket) / ROBOT_MASS_KG
        self.camera = camera
        self.substeps = int(substeps)
        self.difficulty = float(difficulty)
        self.rng = np.random.default_rng(seed)
        self._dt = CONTROL_PERIOD_S / self.substeps
        self._params = np.array([self._dt, STEER_RATE_RPS * self._dt, BALL_ROLL_DECEL_MPS2,
                                 WALL_RESTITUTION, BUMPER_RESTITUTION, BUMPER_GRIP,
                                 KEEPER_RESTITUTION, float(self.pocket), *self._keeper_rule,
                                 self._gyr2])
        self._arcs: np.ndarray | None = None  #: numba kernel's settled-steering arcs
        z = np.zeros(self.n)
        self.steer = np.zeros((self.n, 4))  #: learner's module steering angles, rad
        self.keeper_steer = z.copy()  #: keeper's (common) module steering angle, rad
        self._keeper_target = z.copy()  #: the keeper's last commanded steering angle, rad
        self.lx, self.ly, self.lyaw = z.copy(), z.copy(), z.copy()
        self.bx, self.by, self.bvx, self.bvy = z.copy(), z.copy(), z.copy(), z.copy()
        self.kx, self.ky, self.kyaw = z.copy(), z.copy(), z.copy()
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.done = np.zeros(self.n, dtype=bool)
        self.in_contact = np.zeros(self.n, dtype=bool)
        self.keeper_speed = np.zeros(self.n)
        self._feats: np.ndarray | None = None  #: last features of every trial
        self._cam_params: np.ndarray | None = None  #: the camera as the kernel's vector
        self._vis: np.ndarray | None = None  #: scratch: the kernel's visibility flags
        self.set_keeper_speed(keeper_speed)
        self.reset()

    # --- control ---------------------------------------------------------------------------
    def set_keeper_speed(self, speed, mask=None) -> None:
        """Set the keeper's speed fraction (0..1 of ``VMAX_MPS``) for all trials or ``mask``.

        Takes effect from the next step, also in running trials.
        """
        if isinstance(speed, (int, float)) and not isinstance(speed, bool):  # the common case
            if not 0.0 <= speed <= 1.0:  # (NaN fails too)
                raise ValueError(f"keeper speed fraction must be in [0, 1], got {speed!r}")
            if mask is None:
                self.keeper_speed[:] = speed
            else:
                self.keeper_speed[np.asarray(mask, bool)] = speed
            return
        s = np.asarray(speed, dtype=float)
        if np.any(s < 0) or np.any(s > 1) or not np.all(np.isfinite(s)):
            raise ValueError(f"keeper speed fraction must be in [0, 1], got {speed!r}")
        if mask is None:
            self.keeper_speed[:] = s
        else:
            self.keeper_speed[np.asarray(mask, bool)] = s if s.ndim == 0 else s[mask]

    def reset(self, starts: Starts | None = None, *, seed: int | None = None, mask=None,
              difficulty: float | None = None, copy: bool = True) -> np.ndarray:
        """Start new trials.

        Args:
            starts: start poses, one row per reset trial (``len == n`` without ``mask``, or
                ``== mask.sum()``); ``None`` samples them with :func:`sim.rules.sample_starts`.
            seed: re-seed the start sampler first.
            mask: bool ``(n,)``; reset only these trials (the others keep running). Only
                their features are projected anew; the others' are the ones of the last
                :meth:`step` / :meth:`features` call (poses must change only through this
                class's methods).
            difficulty: start difficulty for sampled starts (default: the constructor's).
            copy: False returns the simulator's own feature buffer instead of a copy (with
                ``mask``): valid until the next :meth:`step` or :meth:`reset`, which update
                it in place (for a loop that reads it before stepping again; it saves a
                160 kB copy per call at batch 1024).

        Returns:
            The features of all trials after the reset, ``(n, 20)``.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        idx = np.arange(self.n) if mask is None else np.flatnonzero(np.asarray(mask, bool))
        if len(idx) and (mask is None or len(np.asarray(mask)) == self.n):
            if starts is None:
                d = self.difficulty if difficulty is None else difficulty
                starts = sample_starts(self.rng, len(idx), difficulty=d, pocket=self.pocket)
            if len(starts) != len(idx):
                raise ValueError(f"got {len(starts)} starts for {len(idx)} trials to reset")
            fields = (starts.learner_x, starts.learner_y, starts.learner_yaw, starts.ball_x,
                      starts.ball_y, starts.keeper_x, starts.keeper_y, starts.keeper_yaw)
            if all(type(f) is np.ndarray and f.dtype == np.float64 and f.shape == idx.shape
                   for f in fields):  # sampled starts: one compiled loop
                from sim.fastsim_kernel import reset_rows

                reset_rows(idx, *fields, self.lx, self.ly, self.lyaw, self.bx, self.by,
                           self.bvx, self.bvy, self.kx, self.ky, self.kyaw, self.steer,
                           self.keeper_steer, self._keeper_target, self.steps, self.done,
                           self.in_contact)
                return self._reset_features(mask, idx, copy)
            self.lx[idx], self.ly[idx] = starts.learner_x, starts.learner_y
            self.lyaw[idx] = starts.learner_yaw
            self.bx[idx], self.by[idx] = starts.ball_x, starts.ball_y
            self.bvx[idx], self.bvy[idx] = 0.0, 0.0
            self.kx[idx], self.ky[idx], self.kyaw[idx] = (starts.keeper_x, starts.keeper_y,
                                                          starts.keeper_yaw)
            self.steer[idx] = 0.0
            self.keeper_steer[idx] = 0.0
            self._keeper_target[idx] = 0.0
            self.steps[idx] = 0
            self.done[idx] = False
            self.in_contact[idx] = False
        elif mask is not None and len(np.asarray(mask)) != self.n:
            raise ValueError(f"mask must have shape ({self.n},), got {np.shape(mask)}")
        return self._reset_features(mask, idx, copy)

    def _reset_features(self, mask, idx, copy: bool = True) -> np.ndarray:
        """:meth:`reset`'s result: all features, the reset trials' projected anew."""
        if mask is None or self._feats is None:
            return self.features()
        if len(idx):  # only the reset trials moved: project just those, in place
            from sim.projection import features_into

            if self._vis is None:
                self._vis = np.empty((self.n, 3), dtype=bool)
            features_into(self._cam_params, self.lx, self.ly, self.lyaw, self.bx, self.by,
                          self.kx, self.ky, self.kyaw, self._feats, self._vis,
                          np.asarray(mask, dtype=bool))
        return self._feats.copy() if copy else self._feats

    def place(self, i: int, learner=None, ball=None, keeper=None) -> None:
        """Teleport trial ``i``'s objects (``(x, y, yaw)``, ``(x, y)``, ``(x, y, yaw)``);
        zeroes the ball's velocity."""
        if learner is not None:
            self.lx[i], self.ly[i], self.lyaw[i] = learner
        if ball is not None:
            self.bx[i], self.by[i] = ball
            self.bvx[i] = self.bvy[i] = 0.0
        if keeper is not None:
            self.kx[i], self.ky[i], self.kyaw[i] = keeper
        self._feats = None  # the cached features no longer hold

    def poses(self) -> dict[str, np.ndarray]:
        """Copies of the ground-truth poses (for tests and plots; learners must not read it)."""
        return {"learner": np.stack([self.lx, self.ly, self.lyaw], -1),
                "keeper": np.stack([self.kx, self.ky, self.kyaw], -1),
                "ball": np.stack([self.bx, self.by], -1),
                "ball_velocity": np.stack([self.bvx, self.bvy], -1)}

    def features(self, idx=None) -> np.ndarray:
        """The learner's camera features of every trial, ``(n, 20)`` (or of the trials
        ``idx`` only, ``(len(idx), 20)``)."""
        from sim.projection import camera_params, features_into

        if idx is None:
            p = (self.lx, self.ly, self.lyaw, self.bx, self.by, self.kx, self.ky, self.kyaw)
        else:
            p = tuple(v[idx] for v in (self.lx, self.ly, self.lyaw, self.bx, self.by, self.kx,
                                       self.ky, self.kyaw))
        out = np.empty((len(p[0]), FEATURE_DIM))
        # The kernel directly: the pose arrays are (n,) float64 arrays (numba would compile
        # the kernel for any other layout or dtype they were given, with the same results).
        if self._cam_params is None:
            self._cam_params = camera_params(self.camera)
        features_into(self._cam_params, *p, out, np.empty((len(p[0]), 3), dtype=bool))
        if idx is None:
            self._feats = out.copy()
        return out

    def step(self, actions, copy: bool = True, features: bool = True) -> StepResult:
        """Advance every running trial by one control period with its action (0..6).

        ``copy``: False puts the simulator's own feature buffer in the result, not a copy
        (as :meth:`reset`'s ``copy``). ``features``: False skips the camera projection (the
        result's ``features`` is None; the next call that needs them projects every trial),
        for a controller that does not look (measured: 40-50 % of a step at batch 1024)."""
        a = np.asarray(actions)
        if a.shape != (self.n,):
            raise ValueError(f"actions must have shape ({self.n},), got {a.shape}")
        from sim.fastsim_kernel import all_in_range

        if a.dtype.kind not in "iu" or not all_in_range(a, NUM_ACTIONS):
            raise ValueError(f"actions must be integers in 0..{NUM_ACTIONS - 1}")
        live = ~self.done
        # The robots touch where their bodies met in a sub-step (sim.rules: the collision);
        # a contact lasts while they stay within CONTACT_MARGIN_M (compiled).
        touch = self._physics(a, live)
        from sim.fastsim_kernel import keeper_touch, step_events

        keeper_touch(self.lx, self.ly, self.lyaw, self.kx, self.ky, self.kyaw,
                     POCKET_REACH_M if self.pocket else BOX_REACH_M, CONTACT_MARGIN_M,
                     self._touch_rects, touch, self.in_contact)

        # Contact, step count, the events of sim.rules.ball_event and the time-out (compiled).
        goal, out, timeout, collision = (np.empty(self.n, dtype=bool) for _ in range(4))
        step_events(live, touch, self.in_contact, self.steps, self.bx, self.by, self.bvx,
                    self.bvy, self.done, TIMEOUT_STEPS, goal, out, timeout, collision)
        if features:
            feats = self._step_features(live)
            feats = feats.copy() if copy else feats
        else:
            feats = self._feats = None  # the trials moved: the cache no longer holds
        return StepResult(feats, goal, out, timeout, collision, self.done.copy(),
                          self.steps.copy())

    def _step_features(self, live) -> np.ndarray:
        """:meth:`features` after a step: only the trials that ran (``live``) are projected
        anew; a finished trial's poses are frozen, so its cached features still hold (equal
        to projecting it again). Measured: an evaluation's last trials run with most of the
        batch finished, and projecting those rows was a third of its time."""
        if self._feats is None:
            self.features()
            return self._feats
        from sim.projection import features_into

        p = (self.lx, self.ly, self.lyaw, self.bx, self.by, self.kx, self.ky, self.kyaw)
        if self._vis is None:
            self._vis = np.empty((self.n, 3), dtype=bool)
        features_into(self._cam_params, *p, self._feats, self._vis, live)
        return self._feats

    # --- physics ---------------------------------------------------------------------------
    def _physics(self, a, live) -> np.ndarray:
        """All sub-steps of one control period; returns where the robots' bodies met
        (bool ``(n,)``, a new array)."""
        if self.physics != "numba":
            overlap = np.zeros(self.n, dtype=bool)
            for _ in range(self.substeps):
                overlap |= PHYSICS[self.physics](self, a, live)
            return overlap
        from sim.fastsim_kernel import physics_step, settled_arcs

        if self._arcs is None:
            self._arcs = settled_arcs(_MOD_SPEED, _MOD_STEER, self._dt)
        overlap = np.empty(self.n, dtype=bool)
        physics_step(a.astype(np.int64, copy=False), live, self.substeps, self._params,
                     _MOD_SPEED, _MOD_STEER, self._arcs, self.keeper_speed, self.lx, self.ly,
                     self.lyaw, self.steer, self.kx, self.ky, self.kyaw, self.keeper_steer,
                     self._keeper_target, self.bx, self.by, self.bvx, self.bvy, overlap)
        return overlap


__all__ = ["FastSim", "StepResult", "SUBSTEPS", "TIMEOUT_STEPS",
           "EVENT_GOAL", "EVENT_TIMEOUT"]
