"""Controllers that learn nothing, evaluated in the same units as the learned policies.

A learned result is reported beside the policies it must beat, measured the same way (the
fast simulator, the full start distribution, the same keeper speeds, greedy and with the
learner's share of random actions):

* ``"forward"``: always the action "forward" (no state at all);
* ``"random"``: a uniformly random action every control period;
* ``"expert"``: :func:`feature_expert`, the hand-written controller on the raw camera
  features (chase the ball, then push it towards the goal's image centroid). It knows
  nothing of the keeper.

:func:`evaluate_controller` returns the same fields as :func:`learning.train.evaluate`.

Two more baselines need the learner's identified model: :func:`expert_table` tabulates the
expert on the learner's own discrete state (its majority action in each state, over its
rollouts at every keeper speed of the evaluation) as a greedy table policy, acted on with the
learner's hold rule (``"expert-table"``) or with a held action ending at any change of the
discrete state (``"expert-table-nohold"``). A table is a lower bound on what the learner's
state and decision rule can hold: a learner below it leaves behind a policy its own tables can
express.
"""

from __future__ import annotations

import numpy as np

from sim.fastsim import FastSim
from spec.kinematics import ACTION_BY_NAME, NUM_ACTIONS

CONTROLLERS = ("forward", "random", "expert")
#: keeper components of the expert's table: the smallest state the schedules start from
TABLE_KEEPER_DIM = 1
FORWARD = ACTION_BY_NAME["forward"].index
LEFT, RIGHT = ACTION_BY_NAME["forward_left"].index, ACTION_BY_NAME["forward_right"].index
#: ball lower in the image than this (normalised y) = on or at the bumper
NEAR_BALL_Y = 0.25


def feature_expert(features: np.ndarray, last_right: np.ndarray,
                   goal_right: np.ndarray | None = None) -> np.ndarray:
    """Actions ``(B,)`` of the hand-written controller from features ``(B, 20)`` and, per
    trial, whether the ball (``last_right``) and the goal (``goal_right``; None = no goal
    memory: push straight on) were last seen right of the image centre.

    Ball out of view: turn towards where it was last seen. Ball far: steer towards it. Ball
    on the bumper: steer towards the goal's image centroid (or, with the goal out of view,
    towards the side it was last seen on).
    """
    f = np.asarray(features, float)
    bvis, gvis = f[:, 0] > 0, f[:, 4] > 0
    bx, by, gx = f[:, 1], f[:, 2], f[:, 5]
    act = np.where(last_right, RIGHT, LEFT)
    near = bvis & (by > NEAR_BALL_Y)
    far = bvis & ~near
    act = np.where(far, np.where(bx < -0.15, LEFT, np.where(bx > 0.15, RIGHT, FORWARD)), act)
    tgt = np.where(gvis, gx, bx if goal_right is None else np.where(goal_right, 1.0, -1.0))
    act = np.where(near, np.where(tgt < -0.2, LEFT, np.where(tgt > 0.2, RIGHT, FORWARD)), act)
    return act.astype(np.int64)


def evaluate_controller(name: str, n_trials: int, speed: float = 0.0, seed: int = 0,
                        epsilon: float = 0.0, batch: int = 1024, difficulty: float = 1.0,
                        pocket: bool = False, keeper: str = "box") -> dict:
    """Success and collision rates of controller ``name`` (:data:`CONTROLLERS`) over
    ``n_trials`` trials (run ``batch`` at a time, each batch a fresh simulator seeded from
    ``seed``), with a uniformly random action instead of the controller's with probability
    ``epsilon``."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; use one of {list(CONTROLLERS)}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    rng = np.random.default_rng(seed)
    goals = collisions = 0
    for start in range(0, n_trials, batch):
        n = min(batch, n_trials - start)
        sim = FastSim(n, keeper_speed=speed, seed=int(rng.integers(2**31)),
                      difficulty=difficulty, pocket=pocket, keeper=keeper)
        g, c = _rollout(sim, name, rng, epsilon)
        goals += int(g.sum())
        collisions += int(c.sum())
    return {"trials": n_trials, "speed": speed, "epsilon": epsilon, "difficulty": difficulty,
            "controller": name, "success": goals / n_trials, "collision": collisions / n_trials}


def _rollout(sim: FastSim, name: str, rng: np.random.Generator, epsilon: float,
             observe=None):
    """Run every trial of ``sim`` to its end; per trial (goal, had a collision).
    ``observe(features, own, taken, running)`` is called before every step with the
    controller's own actions and the actions taken (some replaced by random ones)."""
    n = sim.n
    f = sim.features()
    ball_right, goal_right = np.zeros(n, bool), np.zeros(n, bool)
    goal, collided, done = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    while not done.all():
        if name == "forward":
            a = np.full(n, FORWARD, np.int64)
        elif name == "random":
            a = rng.integers(0, NUM_ACTIONS, n)
        else:
            ball_right = np.where(f[:, 0] > 0, f[:, 1] > 0, ball_right)
            goal_right = np.where(f[:, 4] > 0, f[:, 5] > 0, goal_right)
            a = feature_expert(f, ball_right, goal_right)
        own = a
        if epsilon > 0:
            a = np.where(rng.random(n) < epsilon, rng.integers(0, NUM_ACTIONS, n), a)
        if observe is not None:
            observe(f, own, a, ~done)
        # only the expert looks; its features are read before the next step
        res = sim.step(a, copy=False, features=name == "expert")
        goal |= res.goal & ~done
        collided |= res.collision & ~done
        done, f = res.done, res.features
    return goal, collided


def expert_table(models: dict, quantiser, speeds, trials: int, seed: int = 0,
                 epsilon: float = 0.1, pocket: bool = False, keeper: str = "box",
                 hold_on: dict | None = None):
    """The expert's majority action in each discrete state of the learner's state (ball and
    goal codes, :data:`TABLE_KEEPER_DIM` keeper components), over ``trials`` rollouts at each
    keeper speed of ``speeds`` from the full starts with ``epsilon`` random actions, as a greedy
    table policy (:class:`learning.policy.LearnedPolicy`, plain table, hold cap 20, the given
    ``hold_on`` rule; states the expert never met keep all-zero values).

    It is coded the way the learner codes its inputs (:class:`learning.policy.StateCoder`,
    the previous period's action as the estimators' input), so the table acts on exactly the
    states the learner's tables are indexed by.
    """
    from learning.modular import ModularQ
    from learning.policy import LearnedPolicy, StateCoder, action_codes, check_hold_on

    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    q = ModularQ(models["ball"].order, models["goal"].order, TABLE_KEEPER_DIM, plain=True)
    check_hold_on(hold_on, q)
    counts = np.zeros(q.q_comb.shape)
    rng = np.random.default_rng(seed)
    for speed in speeds:
        sim = FastSim(trials, keeper_speed=float(speed), seed=int(rng.integers(2**31)),
                      difficulty=1.0, pocket=pocket, keeper=keeper)
        coder = StateCoder(models, quantiser, TABLE_KEEPER_DIM, trials)
        u_prev = np.zeros((trials, 2))

        def observe(f, own, taken, running, coder=coder):
            nonlocal u_prev
            b, g, k = coder.codes(u_prev, f)
            c = q.comb_state(q.shoot_state(b, g), k)
            np.add.at(counts, (c[running], own[running]), 1.0)
            u_prev = action_codes(taken)

        _rollout(sim, "expert", rng, epsilon, observe)
    seen = np.flatnonzero(counts.sum(1) > 0)
    q.q_comb[seen, counts[seen].argmax(1)] = 1.0
    meta = {"mode": "expert-table", "pocket": bool(pocket), "keeper": str(keeper),
            "hold_on": hold_on, "speed": float(max(speeds, default=0.0))}
    return LearnedPolicy(models, quantiser, q, 20, meta)
