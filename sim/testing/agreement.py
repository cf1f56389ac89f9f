"""Agreement of the fast simulator (:class:`sim.fastsim.FastSim`) with the pybullet world
(:class:`sim.world.PybulletWorld`): shared by ``tests/sim/test_sim_agreement.py`` and
``benchmarks/bench_sim_agreement.py``.

A *rollout* is a start from :func:`sim.rules.sample_starts`, a keeper speed and an open-loop
action sequence. Both simulators play the same rollout; we compare

* poses after every control period over the first :data:`POSE_HORIZON_STEPS` periods (1 s):
  learner ``(x, y)`` and yaw, keeper ``(x, y)``, ball ``(x, y)``;
* the *event types* seen during the whole rollout: the set of ``goal``, ``ball_out`` and
  ``collision`` (a rollout is far shorter than the time-out). Both simulators stop at a
  terminal event.

Rollout generator (decisions, so that events actually occur and are compared):

* durations 1-3 s (10-30 control periods), uniform;
* starts from ``sample_starts`` with a difficulty drawn uniformly from
  :data:`DIFFICULTIES` (the easy starts put the learner behind the ball facing the goal, so
  goals happen); starts where the ball or the keeper overlaps the learner are redrawn
  (:func:`start_is_clear`);
* keeper speed fraction from :data:`KEEPER_SPEEDS`;
* actions uniformly random over the 7 actions in half the rollouts and over the three
  forward actions in the other half (pushing rollouts: they produce the goals and the
  collisions), each held for 2-5 control periods (as a learner holds its action).

*Contact rollouts* (:func:`make_contact_rollouts`) drive the learner into a moving keeper,
which random rollouts rarely do: the learner starts 0.5-1.5 m in front of the keeper on its
guard line, facing it within +-0.7 rad; the ball lies between them in half the rollouts
(the learner pushes it into the keeper, as a shot does), anywhere in front of the goal in
the others (the keeper follows it); the keeper speed is one of
:data:`CONTACT_KEEPER_SPEEDS`; the actions are mostly forward (0.55; 0.15 each forward-left
and forward-right, 0.15 uniformly random), held 2-5 periods, for 2-4 s. There we compare
the collisions: per rollout, whether each simulator saw one and how many.

The fast simulator runs all rollouts of a batch at once (one ``FastSim`` of ``n`` trials);
the pybullet world runs them one after another, re-built by ``reset`` for each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.fastsim import FastSim
from sim.keeper import GUARD_X_MAX_M, KEEPER_YAW_RAD
from sim.rules import Starts, sample_starts, start_is_clear
from spec.field import CONTROL_PERIOD_S, GOAL_HALF_WIDTH_M, HALF_WIDTH_M
from spec.kinematics import ACTION_BY_NAME, ACTIONS, NUM_ACTIONS, action_to_modules

POSE_HORIZON_STEPS = int(round(1.0 / CONTROL_PERIOD_S))  #: poses compared over 1 s
MIN_STEPS, MAX_STEPS = 10, 30  #: rollout length, control periods (1-3 s)
KEEPER_SPEEDS = (0.0, 0.5, 1.0)
DIFFICULTIES = (0.0, 0.5, 1.0)
HOLD_MIN, HOLD_MAX = 2, 5  #: an action is held this many control periods
EVENT_TYPES = ("goal", "ball_out", "collision")
_FORWARD = np.array([ACTION_BY_NAME[n].index for n in ("forward", "forward_left",
                                                        "forward_right")])
CONTACT_KEEPER_SPEEDS = (0.0, 0.2, 0.4, 1.0)
CONTACT_MIN_STEPS, CONTACT_MAX_STEPS = 20, 40  #: contact rollout length (2-4 s)


@dataclass(frozen=True)
class Rollouts:
    """A batch of ``n`` rollout specifications.

    Attributes:
        starts: start poses, ``len == n``.
        keeper_speed: keeper speed fraction per rollout, ``(n,)``.
        actions: action index per control period, ``(n, MAX_STEPS)`` int.
        steps: rollout length in control periods, ``(n,)`` int.
    """

    starts: Starts
    keeper_speed: np.ndarray
    actions: np.ndarray
    steps: np.ndarray

    def __len__(self) -> int:
        return len(self.steps)


def make_rollouts(rng: np.random.Generator, n: int) -> Rollouts:
    """``n`` seeded random rollouts (see the module docstring for the distribution)."""
    rows = []
    for d in rng.choice(DIFFICULTIES, n):
        rows.append(sample_starts(rng, 1, difficulty=float(d)))
    starts = Starts(*(np.concatenate([getattr(r, f) for r in rows])
                      for f in Starts.__dataclass_fields__))
    keeper_speed = rng.choice(KEEPER_SPEEDS, n)
    actions = np.zeros((n, MAX_STEPS), dtype=np.int64)
    pushing = rng.random(n) < 0.5
    for i in range(n):
        t = 0
        while t < MAX_STEPS:
            hold = int(rng.integers(HOLD_MIN, HOLD_MAX + 1))
            a = rng.choice(_FORWARD) if pushing[i] else rng.integers(NUM_ACTIONS)
            actions[i, t:t + hold] = a
            t += hold
    steps = rng.integers(MIN_STEPS, MAX_STEPS + 1, n)
    return Rollouts(starts, keeper_speed, actions, steps)


def make_contact_rollouts(rng: np.random.Generator, n: int, pocket: bool = False) -> Rollouts:
    """``n`` seeded rollouts into a moving keeper (module docstring); ``pocket``: the starts
    are clear of the learner's pocket guides too."""
    fields = {f: np.empty(n) for f in Starts.__dataclass_fields__}
    i = 0
    while i < n:
        kx, ky = GUARD_X_MAX_M, rng.uniform(-GOAL_HALF_WIDTH_M, GOAL_HALF_WIDTH_M)
        dist, bearing = rng.uniform(0.5, 1.5), np.pi + rng.uniform(-1.0, 1.0) * np.pi / 3
        lx = kx + dist * np.cos(bearing)
        ly = np.clip(ky + dist * np.sin(bearing), -HALF_WIDTH_M + 0.35, HALF_WIDTH_M - 0.35)
        lyaw = np.angle(np.exp(1j * (np.arctan2(ky - ly, kx - lx) + rng.uniform(-0.7, 0.7))))
        if rng.random() < 0.5:  # the ball on the way: the learner pushes it into the keeper
            f = rng.uniform(0.3, 0.8)
            bx, by = lx + f * (kx - lx), ly + f * (ky - ly)
        else:
            bx, by = rng.uniform(0.5, 2.6), rng.uniform(-1.5, 1.5)
        row = Starts(*(np.array([v]) for v in (lx, ly, lyaw, bx, by, kx, ky, KEEPER_YAW_RAD)))
        if start_is_clear(row, pocket)[0]:
            for f in fields:
                fields[f][i] = getattr(row, f)[0]
            i += 1
    keeper_speed = rng.choice(CONTACT_KEEPER_SPEEDS, n)
    actions = np.zeros((n, CONTACT_MAX_STEPS), dtype=np.int64)
    for i in range(n):
        t = 0
        while t < CONTACT_MAX_STEPS:
            hold = int(rng.integers(HOLD_MIN, HOLD_MAX + 1))
            u = rng.random()
            a = (_FORWARD[0] if u < 0.55 else _FORWARD[1] if u < 0.7 else _FORWARD[2]
                 if u < 0.85 else rng.integers(NUM_ACTIONS))
            actions[i, t:t + hold] = a
            t += hold
    steps = rng.integers(CONTACT_MIN_STEPS, CONTACT_MAX_STEPS + 1, n)
    return Rollouts(Starts(**fields), keeper_speed, actions, steps)


@dataclass
class Trace:
    """What one simulator did in a batch of rollouts.

    Attributes:
        poses: ``(n, POSE_HORIZON_STEPS, 8)``: learner x, y, yaw, keeper x, y, yaw, ball x, y
            after each of the first control periods (NaN after a terminal event).
        events: per rollout, the set of event types seen.
        collisions: per rollout, the number of collision events (contacts entered), ``(n,)``.
    """

    poses: np.ndarray
    events: list[frozenset[str]]
    collisions: np.ndarray


def run_fast(r: Rollouts, pocket: bool = False, keeper: str = "box") -> Trace:
    """Play every rollout in one batched :class:`FastSim` (``pocket``: its ball pocket;
    ``keeper``: its keeper rule, :data:`sim.keeper.KEEPER_RULES`)."""
    n = len(r)
    sim = FastSim(n, keeper_speed=r.keeper_speed, pocket=pocket, keeper=keeper)
    sim.reset(r.starts)
    poses = np.full((n, POSE_HORIZON_STEPS, 8), np.nan)
    events: list[set[str]] = [set() for _ in range(n)]
    collisions = np.zeros(n, dtype=np.int64)
    for t in range(int(r.steps.max())):
        active = t < r.steps
        was_done = sim.done.copy()
        # Rollouts past their length play "stop" but their events are not counted.
        res = sim.step(np.where(active, r.actions[:, t], 0))
        for i in np.flatnonzero(active & ~was_done):
            events[i].update(e for e in res.events(i) if e in EVENT_TYPES)
        collisions += res.collision & active & ~was_done
        if t < POSE_HORIZON_STEPS:
            p = sim.poses()
            row = np.concatenate([p["learner"], p["keeper"], p["ball"]], axis=1)
            poses[:, t] = np.where((active & ~was_done)[:, None], row, np.nan)
    return Trace(poses, [frozenset(e) for e in events], collisions)


def run_world(world, r: Rollouts) -> Trace:
    """Play every rollout in one :class:`sim.world.PybulletWorld`, one after another.

    The world's keeper speed is its config's; rollouts whose keeper speed differs are played
    by the world given in a dict ``{speed: world}`` instead (pass that dict as ``world``).
    """
    n = len(r)
    poses = np.full((n, POSE_HORIZON_STEPS, 8), np.nan)
    events: list[frozenset[str]] = []
    collisions = np.zeros(n, dtype=np.int64)
    for i in range(n):
        w = world[float(r.keeper_speed[i])] if isinstance(world, dict) else world
        w.reset(r.starts.row(i))
        seen: set[str] = set()
        for t in range(int(r.steps[i])):
            a = ACTIONS[int(r.actions[i, t])]
            speed, steer = action_to_modules(a.v, a.phi)
            w.apply_module_command("learner", speed, steer)
            new = w.step(CONTROL_PERIOD_S)
            seen.update(e for e in new if e in EVENT_TYPES)
            collisions[i] += new.count("collision")
            if t < POSE_HORIZON_STEPS:
                p = w.poses()
                poses[i, t] = (*p["learner"], *p["keeper"], *p["ball"])
            if w.done:
                break
        events.append(frozenset(seen))
    return Trace(poses, events, collisions)


def make_worlds(seed: int = 0, pocket: bool = False, keeper: str = "box",
                speeds=KEEPER_SPEEDS) -> dict:
    """One pybullet world per keeper speed of ``speeds`` (close them after); ``pocket``: the
    learner carries its ball pocket; ``keeper``: the keeper rule."""
    from sim.world import PybulletWorld, WorldConfig

    return {s: PybulletWorld(WorldConfig(keeper_speed=s, seed=seed, learner_pocket=pocket,
                                         keeper_rule=keeper))
            for s in speeds}


@dataclass(frozen=True)
class Errors:
    """Per-rollout maximum error over the compared periods (m, rad), each ``(n,)``; NaN
    where no period was compared in both simulators."""

    learner: np.ndarray
    learner_yaw: np.ndarray
    keeper: np.ndarray
    ball: np.ndarray


def pose_errors(a: Trace, b: Trace) -> Errors:
    """Largest position / heading difference of each rollout over the periods both
    simulators played (before either's terminal event)."""
    d = a.poses - b.poses

    def worst(x):
        with np.errstate(all="ignore"):
            x = np.where(np.isnan(x), -np.inf, x)
            m = x.max(axis=1)
        return np.where(np.isinf(m), np.nan, m)

    yaw = np.abs(np.angle(np.exp(1j * d[..., 2])))
    return Errors(worst(np.hypot(d[..., 0], d[..., 1])), worst(yaw),
                  worst(np.hypot(d[..., 3], d[..., 4])), worst(np.hypot(d[..., 6], d[..., 7])))


def event_agreement(a: Trace, b: Trace) -> np.ndarray:
    """Bool ``(n,)``: both simulators saw the same set of event types in the rollout."""
    return np.array([x == y for x, y in zip(a.events, b.events)])


def event_table(a: Trace, b: Trace) -> dict[str, tuple[int, int, int]]:
    """Per event type: (rollouts with it in both, only in ``a``, only in ``b``)."""
    out = {}
    for e in EVENT_TYPES:
        ia = np.array([e in x for x in a.events])
        ib = np.array([e in x for x in b.events])
        out[e] = (int((ia & ib).sum()), int((ia & ~ib).sum()), int((~ia & ib).sum()))
    return out


@dataclass(frozen=True)
class CollisionAgreement:
    """How the two simulators' collisions compare over a batch of rollouts.

    Attributes:
        agreement: fraction of rollouts where both saw a collision or neither did.
        rate_a, rate_b: fraction of rollouts with a collision in each simulator.
        ratio: ``rate_a / rate_b`` (NaN when ``rate_b`` is 0).
        events_a, events_b: mean collision events (contacts entered) per rollout.
        only_a, only_b: rollouts with a collision in that simulator only.
    """

    agreement: float
    rate_a: float
    rate_b: float
    ratio: float
    events_a: float
    events_b: float
    only_a: int
    only_b: int


def collision_agreement(a: Trace, b: Trace, mask=None) -> CollisionAgreement:
    """:class:`CollisionAgreement` of two traces of the same rollouts (``mask``: a subset)."""
    ca, cb = a.collisions, b.collisions
    if mask is not None:
        ca, cb = ca[mask], cb[mask]
    ha, hb = ca > 0, cb > 0
    rate_a, rate_b = float(ha.mean()), float(hb.mean())
    return CollisionAgreement(float((ha == hb).mean()), rate_a, rate_b,
                              rate_a / rate_b if rate_b > 0 else float("nan"),
                              float(ca.mean()), float(cb.mean()), int((ha & ~hb).sum()),
                              int((~ha & hb).sum()))


#: Stated pose tolerances over 1 s of a random rollout (m, rad). Both simulators slew the
#: steering at ``STEER_RATE_RPS``; what is left is how they resolve contacts (robot-robot
#: blocking, ball pushes and bounces), which makes the tail: over 1,000 rollouts (seed 0)
#: 96-98 % of the rollouts are within these bounds for every quantity (p90 errors: learner
#: 7 mm, heading 0.023 rad, keeper 0.016 m, ball 0.09 m).
POSE_TOLERANCE = {"learner": 0.05, "learner_yaw": 0.10, "keeper": 0.08, "ball": 0.20}


def within_tolerance(err: Errors) -> dict[str, float]:
    """Fraction of the compared rollouts within :data:`POSE_TOLERANCE`, per quantity."""
    out = {}
    for k, tol in POSE_TOLERANCE.items():
        v = getattr(err, k)
        v = v[~np.isnan(v)]
        out[k] = float(np.mean(v <= tol)) if len(v) else float("nan")
    return out
