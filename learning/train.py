"""The training runner: identification data, the model, and batched modular Q-learning runs.

One run = ``trials`` trials of the fast simulator, ``batch`` of them in flight at once, all
updating one set of tables (batched updates, :mod:`learning.qlearning`). The learner sees only
the camera features (:mod:`learning.policy` state pipeline); nothing here reads the
simulator's ground truth.

Learning protocol (decisions; ``experiments/learner/NOTEBOOK.md`` measures what each is worth):
    * **State-action deviation**: an action is held until the discrete state changes or for
      at most ``hold_cap`` control periods; one Q step spans one such decision, the rewards
      inside it are summed, and gamma discounts per decision.
    * Rewards: +1 goal, -0.3 on entering a contact with the keeper (once per contact).
    * A trial ends at a goal, when the ball leaves the field, or at the timeout; all three are
      terminal transitions (a timeout is treated as terminal with reward 0).
    * **Learning from Easy Missions** (``lem=True``): starts drawn at the
      :class:`learning.curriculum.EasyMissions` difficulty; the paper's speed schedule starts
      once the starts are at full difficulty.
    * The keeper's speed and the start difficulty of a trial are the schedules' when the
      trial starts. The schedules (easy missions, then the speed/axis scheduler) see
      finished trials in start order (:class:`StartOrder`) and count only the trials
      started under their current setting, as in the paper's one-trial-at-a-time runs.
      Why: with 1,024 trials in flight, the first trials to finish after a change are the
      quick successes begun under the old setting; counted in finishing order they raised
      the easy-missions level every 300 trials before any trial at the new level was
      judged (``experiments/learner/NOTEBOOK.md`` section 10.1).
    * ``learner="modular"`` (the paper's, :class:`learning.modular.ModularQ`) or ``"plain"``
      (the non-modular baseline: one table over ball x goal x keeper, summed rewards).
    * Named departure ``lam`` (default ``None`` = the paper's one-step Q-learning): each
      trial's decisions are kept and, when it ends, every module moves towards its offline
      lambda-returns (:func:`learning.qlearning.lambda_returns`; ``lam = 1`` is Monte
      Carlo), instead of the online one-step updates. Measured beside the paper's learner in
      ``experiments/learner/NOTEBOOK.md``.
    * ``eval_every``: periodic frozen-policy evaluations from the full start distribution
      (their time is not counted in ``wall_s``), in ``TrainResult.evals``; with ``keep_best``
      the policy returned is the best-evaluated of those snapshots (its trial and score in
      ``policy.meta["kept_snapshot"]``), not the last table. Why: on these aliased states the
      greedy table never settles (each update demotes the action just tried and failed), so
      the frozen last table scores well below the training rate and swings between
      snapshots (``experiments/learner/NOTEBOOK.md`` section 8).
    * Named departure ``hold_on`` (e.g. ``{"ball": 1, "goal": 2}``): a held action ends
      when the bins of the first ``hold_on[obj]`` components of an object change (or its
      lost code, or the hold cap), not on any change of the discrete state; the Q tables
      stay on the full state. Stored in the policy's meta, applied by :func:`evaluate` and
      :class:`learning.controller.LearnedController`. Why and what it does:
      ``experiments/learner/NOTEBOOK.md`` section 10.6.
    * Named departure ``alpha_end``: the learning rate falls linearly from ``alpha`` to
      ``alpha_end`` over the run's finished trials (section 10.6: a constant 0.05 keeps
      the greedy table moving once it is good).
    * Named departure ``escape``: a decision forced by the hold cap in an unchanged state
      does not re-choose the held action (:func:`learning.qlearning.escape_values`); stored
      in the policy's meta and applied by :func:`evaluate` and
      :class:`learning.controller.LearnedController`. ``eval_escape`` stores it for the
      frozen policy only (training acts without it): measured, escape helps frozen tables
      and did not help while learning (``experiments/learner/NOTEBOOK.md`` section 8).

Result file (JSON, one per run): the config, per-100-trial bins (success rate, collision rate
= fraction of trials with a collision, mean keeper speed, keeper dimension, start difficulty),
every change of speed/dimension/difficulty, and the final evaluation.
"""

from __future__ import annotations

import copy
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from learning import kernels, loop_kernels
from learning.curriculum import ComplexityScheduler, EasyMissions
from learning.local_model import PAPER_ORDERS
from learning.modular import CONFLICT_MARGIN, ModularQ
from learning.policy import (
    OBJECTS,
    LearnedPolicy,
    StateCoder,
    action_codes,
    check_dim,
    check_hold_on,
    hold_params,
)
from learning.qlearning import (
    ALPHA,
    EPSILON,
    GAMMA,
    REWARD_COLLISION,
    REWARD_GOAL,
)
from learning.quantiser import Quantiser
from sim.fastsim import FastSim
from spec.kinematics import ACTION_PHI, ACTION_V, NUM_ACTIONS

BIN_TRIALS = 100
#: model orders are capped at the paper's dimensions (keeper 4, ball 4, goal 2)
MAX_ORDERS = PAPER_ORDERS


# --- identification ----------------------------------------------------------------------------
def collect_exploration(n_trials: int, steps: int, seed: int, keeper_speed: float = 1.0,
                        mean_hold: float = 4.0, batch: int = 512, difficulty: float = 1.0,
                        pocket: bool = False, keeper: str = "box"):
    """Roll out exploring actions (uniform random, each held a geometric number of steps of
    mean ``mean_hold``) in the fast simulator, from starts of the given ``difficulty``
    (:func:`sim.rules.sample_starts`), in the flat-bumper world or with the ball ``pocket``.

    Returns:
        ``(actions (N, T) int, features (N, T, 20))``; ``features[:, t]`` is what the camera
        saw after ``actions[:, t-1]`` (``actions[:, t]`` is chosen after ``features[:, t]``).
        A trial that ended early is cut there; rows after its end repeat its last frame and
        are flagged in the third return value ``valid (N, T) bool``.
    """
    rng = np.random.default_rng(seed)
    acts, feats, valid = [], [], []
    for start in range(0, n_trials, batch):
        n = min(batch, n_trials - start)
        sim = FastSim(n, keeper_speed=keeper_speed, seed=int(rng.integers(2**31)),
                      difficulty=difficulty, pocket=pocket, keeper=keeper)
        f = sim.reset()
        a = rng.integers(0, NUM_ACTIONS, n)
        A, F, V = np.zeros((n, steps), np.int64), np.zeros((n, steps, 20)), np.zeros(
            (n, steps), bool)
        alive = np.ones(n, bool)
        for t in range(steps):
            switch = rng.random(n) < 1.0 / mean_hold
            a = np.where(switch, rng.integers(0, NUM_ACTIONS, n), a)
            A[:, t], F[:, t], V[:, t] = a, f, alive
            res = sim.step(a, copy=False)  # F[:, t] copied its features before
            alive &= ~res.done
            f = res.features
        acts.append(A)
        feats.append(F)
        valid.append(V)
    return np.concatenate(acts), np.concatenate(feats), np.concatenate(valid)


def _visible_segments(vis: np.ndarray, min_len: int):
    """(start, stop) of runs of True of at least ``min_len``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], vis.astype(int), [0]])))
    return [(s, e) for s, e in zip(edges[::2], edges[1::2]) if e - s >= min_len]


def identify_models(actions, features, valid, max_orders=None, min_segment: int = 30) -> dict:
    """Per-object CVA models from exploration data (visible stretches only, never stitched).

    Each object's model has inputs = the previous action's codes ``(v, phi)`` (the CVA
    convention, :func:`learning.cva.align_actions`) and outputs = its feature block.
    """
    from learning.cva import align_actions, identify
    from learning.policy import FEATURE_SLICES

    max_orders = MAX_ORDERS if max_orders is None else max_orders
    models = {}
    for obj in OBJECTS:
        us, ys = [], []
        for i in range(actions.shape[0]):
            u = align_actions(action_codes(actions[i]))
            y = features[i, :, FEATURE_SLICES[obj]]
            vis = (y[:, 0] > 0) & valid[i]
            for s, e in _visible_segments(vis, min_segment):
                us.append(u[s:e])
                ys.append(y[s:e])
        if not us:
            raise RuntimeError(f"no visible stretch of the {obj} of >= {min_segment} steps in "
                               "the exploration data; collect more")
        models[obj] = identify(us, ys, max_order=max_orders[obj], lag=3)
    return models


def fit_quantiser(models: dict, actions, features, valid, rule: str = "tercile") -> Quantiser:
    """Thresholds (``rule``: :data:`learning.quantiser.RULES`) of each object's estimated
    states over the exploration data (visible steps only), computed with the same state
    pipeline as training."""
    n, steps = actions.shape
    dummy = Quantiser({o: np.zeros((models[o].order, 2)) for o in OBJECTS})
    coder = StateCoder(models, dummy, 1, n)
    u_prev = np.zeros((n, 2))
    samples = {o: [] for o in OBJECTS}
    for t in range(steps):
        xs, lost = coder.states(u_prev, features[:, t])
        for o in OBJECTS:
            keep = (lost[o] == 0) & valid[:, t]
            samples[o].append(xs[o][keep])
        u_prev = action_codes(actions[:, t])
    return Quantiser.fit({o: np.concatenate(samples[o]) for o in OBJECTS}, rule)


#: where the identification's exploration starts (``build_model(starts=...)``)
IDENTIFY_STARTS = {"full": (1.0,), "mixed": (0.0, 0.5, 1.0)}


def build_model(seed: int = 0, n_trials: int = 600, steps: int = 200, starts: str = "full",
                thresholds: str = "tercile", pocket: bool = False, keeper: str = "box"):
    """Exploration at keeper speed 1.0 -> models + quantiser (the paper's step 1-2).

    ``starts``: ``"full"`` (the default) explores from the full start distribution;
    ``"mixed"`` from the easy-mission difficulties 0, 0.5 and 1 in equal thirds, so that
    the data also hold the ball at the bumper and the goal ahead, which the learner meets at
    the easy starts (measured: the ball's bearing component correlates 0.48 with the true
    bearing on full-start data, 0.95 on mixed; ``experiments/learner/NOTEBOOK.md`` sections 9-10).
    The keeper runs at full speed either way, as in the paper. ``thresholds``: the
    quantiser's rule (:data:`learning.quantiser.RULES`). ``pocket``: explore in the
    ball-pocket world. ``n_trials``: exploration trials of ``steps`` periods each; with
    ``starts="mixed"`` in the pocket world, 2,000 instead of 600 lifts what the discrete
    state can hold from the full starts from 63.5 % to 69-72 % (identification seeds 0-2;
    ``experiments/learner/NOTEBOOK.md`` section 10.8).
    """
    if starts not in IDENTIFY_STARTS:
        raise ValueError(f"unknown identification starts {starts!r}; use one of "
                         f"{sorted(IDENTIFY_STARTS)}")
    levels = IDENTIFY_STARTS[starts]
    if n_trials < len(levels):
        raise ValueError(f"identification needs at least one exploration trial per start "
                         f"level ({len(levels)} for starts={starts!r}), got n_trials={n_trials};"
                         f" use a few hundred")
    if len(levels) == 1:
        a, f, v = collect_exploration(n_trials, steps, seed, pocket=pocket, keeper=keeper)
    else:
        parts = [collect_exploration(n_trials // len(levels), steps, seed + 1 + i,
                                     difficulty=d, pocket=pocket, keeper=keeper)
                 for i, d in enumerate(levels)]
        a, f, v = (np.concatenate([p[i] for p in parts]) for i in range(3))
    models = identify_models(a, f, v)
    return models, fit_quantiser(models, a, f, v, thresholds)


# --- training ------------------------------------------------------------------------------------
@dataclass
class TrainConfig:
    """Settings of one run (paper-faithful defaults; departures are named flags)."""

    mode: str = "fixed"
    dim: int = 1
    trials: int = 80_000
    seed: int = 0
    batch: int = 1024
    alpha: float = ALPHA
    gamma: float = GAMMA
    epsilon: float = EPSILON
    hold_cap: int = 20
    speed: float = 0.0
    max_speed: float = 1.0
    lem: bool = True
    lem_levels: tuple = (0.0, 0.25, 0.5, 0.75, 1.0)  #: start difficulties of easy missions
    carry_values: bool = True  #: False = Q reset to 0 when an axis is added (claim C8)
    scheduler: dict = field(default_factory=dict)  #: extra ComplexityScheduler arguments
    learner: str = "modular"  #: "modular" (the paper's) or "plain" (one Q over the full state)
    lam: float | None = None  #: departure: offline lambda-returns at trial end (1 = Monte Carlo)
    eval_every: int = 0  #: every so many finished trials, evaluate the frozen policy ...
    eval_trials: int = 500  #: ... on this many trials from the full start distribution
    keep_best: bool = False  #: with eval_every: the policy kept is the best-evaluated snapshot
    escape: bool = False  #: departure: hold-cap re-decision, same state, skips the held action
    eval_escape: bool = False  #: the policy acts with ``escape`` when frozen (not in training)
    pocket: bool = False  #: the world: flat bumper (default) or the ball pocket (``FastSim``)
    keeper: str = "box"  #: the world: the keeper's rule (:data:`sim.keeper.KEEPER_RULES`)
    #: departure: ``{object: leading components}`` whose change ends a held action (objects
    #: left out: all); None = any change of the discrete state (the paper's group)
    hold_on: dict | None = None
    #: departure: the learning rate falls linearly from ``alpha`` to this over the run's
    #: trials (None = constant ``alpha``, the paper's)
    alpha_end: float | None = None
    #: with ``alpha_end``: the fall starts again from ``alpha`` at every change of keeper
    #: speed or dimension and lasts ``alpha_span`` trials (None: the run's remaining trials)
    alpha_restart: bool = False
    #: with ``alpha_end``: trials over which the learning rate falls (None: the whole run, or
    #: with ``alpha_restart`` what remains of it at each change)
    alpha_span: int | None = None
    lem_max_trials: int = 4000  #: easy missions: trials at a level before moving on anyway
    profile: str = ""  #: the learner set-up this run is a run of (:mod:`learning.profile`)
    reward_collision: float = REWARD_COLLISION  #: reward on entering a contact (the paper's)
    #: the coordination's conflict margin (:class:`learning.modular.ModularQ`)
    conflict_margin: float = CONFLICT_MARGIN
    #: departure: the consistent Bellman operator (a module whose state did not change
    #: bootstraps from the action taken, not the best one; ``kernels.one_step_update``)
    consistent: bool = False


@dataclass
class TrainResult:
    config: dict
    bins: list
    changes: list
    lem_changes: list
    evaluation: dict
    wall_s: float
    steps: int
    policy: LearnedPolicy | None = None
    evals: list = field(default_factory=list)  #: periodic full-start evaluations

    def save(self, out) -> Path:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        d = {"config": self.config, "bins": self.bins, "changes": self.changes,
             "lem_changes": self.lem_changes, "evaluation": self.evaluation,
             "wall_s": self.wall_s, "steps": self.steps, "evals": self.evals}
        (out / "result.json").write_text(json.dumps(d, indent=1))
        if self.policy is not None:
            self.policy.save(out / "policy.npz")
        return out / "result.json"


class _Bins:
    """Per-100-trial bins in trial *start* order (with many trials in flight, finishing
    order would put the quick successes first); a bin is emitted once all its trials ended."""

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self._pending: dict[int, list] = {}

    def add(self, serial, success, collided, speed, dim, difficulty) -> list[dict]:
        b = serial // BIN_TRIALS
        self._pending.setdefault(b, []).append((success, collided, speed, dim, difficulty))
        out = []
        while len(self._pending.get(len(self.rows), ())) == BIN_TRIALS:
            arr = np.array(self._pending.pop(len(self.rows)), float)
            row = {"trial": (len(self.rows) + 1) * BIN_TRIALS,
                   "success": float(arr[:, 0].mean()), "collision": float(arr[:, 1].mean()),
                   "speed": float(arr[:, 2].mean()), "dim": int(arr[:, 3].max()),
                   "difficulty": float(arr[:, 4].mean())}
            self.rows.append(row)
            out.append(row)
        return out


class StartOrder:
    """Hands finished trials to ``consume(*item)`` in start order (serials 0, 1, 2, ...).

    With many trials in flight they finish out of order, quick successes first; a schedule
    fed in finishing order judges a new setting on its first successes. ``add`` returns the
    results of the ``consume`` calls it made (none while an earlier trial is still running).
    """

    def __init__(self, consume) -> None:
        self.consume = consume
        self.next = 0
        self._waiting: dict[int, tuple] = {}

    def add(self, serial: int, *item) -> list:
        if serial < self.next or serial in self._waiting:
            raise ValueError(f"trial {serial} was already handed on")
        self._waiting[serial] = item
        out = []
        while self.next in self._waiting:
            out.append(self.consume(*self._waiting.pop(self.next)))
            self.next += 1
        return out


class _Histories:
    """Per-trial decision histories for the offline lambda-return departure (``cfg.lam``).

    Each trial's transitions ``(shoot state, keeper code, action, goal reward, collision
    reward)`` are kept until it ends; finished trials are queued and their lambda-returns
    (:func:`learning.qlearning.lambda_returns`, from the tables as they are then) applied in
    chunks of at least ``chunk`` trials. The pushes, the queue and the returns are numba
    kernels (:mod:`learning.kernels`); the queue is one flat array of rows plus trial ends.
    """

    def __init__(self, n: int, cap: int, chunk: int = 128) -> None:
        self.buf = np.zeros((n, cap, 5))
        self.len = np.zeros(n, np.int64)
        self.cap, self.chunk = cap, chunk
        self.pend = np.zeros((64 * n, 5))  #: queued rows; grown on demand
        self.offsets = np.zeros(2 * n + 1, np.int64)  #: trial ends in ``pend``
        self.p_rows = self.pending_n = 0

    def push(self, idx, prev_s, prev_k, act, r_goal, r_coll) -> None:
        """Append the transition of the rows ``idx`` (the arrays are whole-batch)."""
        kernels.history_push(self.buf, self.len, idx, prev_s, prev_k, act, r_goal, r_coll)

    def finish(self, idx) -> None:
        need = self.p_rows + int(self.len[idx].sum())
        if need > self.pend.shape[0]:
            grown = np.zeros((max(need, 2 * self.pend.shape[0]), 5))
            grown[:self.p_rows] = self.pend[:self.p_rows]
            self.pend = grown
        if self.pending_n + len(idx) + 1 > self.offsets.shape[0]:
            grown = np.zeros(2 * (self.pending_n + len(idx) + 1), np.int64)
            grown[:self.pending_n + 1] = self.offsets[:self.pending_n + 1]
            self.offsets = grown
        self.p_rows, self.pending_n = kernels.history_finish(
            self.buf, self.len, idx, self.pend, self.p_rows, self.offsets, self.pending_n)

    def drop(self) -> None:
        self.len[:] = 0
        self.p_rows = self.pending_n = 0

    def flush(self, q: ModularQ, cfg, force: bool = False) -> None:
        if not self.pending_n or (self.pending_n < self.chunk and not force):
            return
        if not 0.0 <= cfg.lam <= 1.0:
            raise ValueError(f"lambda must be in [0, 1], got {cfg.lam}")
        p = self.p_rows
        h = self.pend[:p]
        gs, ga, gc = np.empty(p), np.empty(p), np.empty(p)
        kernels.lambda_targets(h, self.offsets, self.pending_n, q.q_shoot, q.q_avoid,
                               q.q_comb, q.relearn, q.n_keeper, float(cfg.gamma),
                               float(cfg.lam), gs, ga, gc)
        self.p_rows = self.pending_n = 0
        s, k, a = (h[:, c].astype(np.int64) for c in range(3))
        q.update_targets(s, k, a, gs, ga, gc, cfg.alpha)


def run_trials(policy: LearnedPolicy, sim: FastSim, coder: StateCoder, n_trials: int,
               rng: np.random.Generator, cfg: TrainConfig, learn: bool,
               on_trial=None, difficulty=lambda: 1.0, speed=lambda: 0.0) -> int:
    """The batched trial loop shared by training (``learn=True``) and evaluation.

    ``on_trial(serial, success, collided, speed, difficulty)`` is called for every finished
    trial (``serial`` = its start order; ``speed`` and ``difficulty`` = its keeper speed and
    start difficulty) and may return ``"grow"`` to add a keeper axis.
    Returns the control steps simulated.

    Speed (the main set-up's 80,000-trial run, 17.8 M trial-steps, one core of this shared
    machine): 23-28 s, of which the camera projection is ~30 %, the physics ~17 %, the
    estimators ~11 %, the Python of this loop and the schedules most of the rest. Finished
    trials that are not restarted (the end of a run, an evaluation's last steps) are skipped
    by the projection and the estimators (``StateCoder.codes(only=...)``); the features are
    read from the simulator's buffer (``copy=False``), which is safe because they are coded
    before the next step.
    """
    q = policy.q
    n = sim.n
    sim.set_keeper_speed(speed())
    trial_diff = np.full(n, difficulty())
    feats = sim.reset(difficulty=float(trial_diff[0]))
    coder.reset()
    u_prev = np.zeros((n, 2))
    act = np.zeros(n, np.int64)
    has_prev = np.zeros(n, bool)
    prev_s = np.zeros(n, np.int64)
    prev_k = np.zeros(n, np.int64)
    held = np.full(n, -1, np.int64)
    hold = np.zeros(n, np.int64)
    r_goal, r_coll = np.zeros(n), np.zeros(n)
    collided = np.zeros(n, bool)
    trial_speed = np.full(n, speed())
    serial = np.arange(n)
    started, finished, steps = min(n, n_trials), 0, 0
    active = serial < n_trials  # trials that count (no new ones past n_trials)
    from sim.fastsim import TIMEOUT_STEPS

    hist = _Histories(n, TIMEOUT_STEPS + 2) if (learn and cfg.lam is not None) else None
    shoot, comb = np.zeros(n, np.int64), np.zeros(n, np.int64)
    rows_d, rows_u = np.zeros(n, np.int64), np.zeros(n, np.int64)
    ended, mask = np.zeros(n, bool), np.zeros(n, bool)
    if not 0.0 <= cfg.epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {cfg.epsilon}")
    marking = learn and not q.plain
    hold_on = policy.meta.get("hold_on")
    check_hold_on(hold_on, q)  # once: a bad value in a loaded policy's meta fails here
    hc = np.zeros(n, np.int64)  # the hold codes (used only with hold_on)
    hp = hold_params(q, hold_on)
    while finished < n_trials:
        bc, gc, k = coder.codes(u_prev, feats, active)
        nd, nu = kernels.decision_rows(bc, gc, k, q.n_goal, q.n_keeper, active, has_prev,
                                       held, hold, cfg.hold_cap, shoot, comb, rows_d, rows_u,
                                       hc, hp)
        if learn and nu:
            upd = rows_u[:nu]
            if hist is not None:
                hist.push(upd, prev_s, prev_k, act, r_goal, r_coll)
            else:
                q.update_rows(upd, prev_s, prev_k, act, r_goal, r_coll, shoot, k, False,
                              cfg.alpha, cfg.gamma, cfg.consistent)
        if nd:
            d = rows_d[:nd]
            if marking:
                kernels.mark_conflicts(d, shoot, k, comb, q.q_shoot, q.q_avoid, q.q_comb,
                                       q.relearn, q.margin)
            # the draws of learning.qlearning.epsilon_greedy, same calls and order
            r_ties = rng.random((nd, q.n_actions))
            r_eps = rng.random(nd)
            r_act = rng.integers(0, q.n_actions, nd)
            kernels.choose_actions(d, shoot, k, comb, q.q_shoot, q.q_avoid, q.q_comb,
                                   q.relearn, bool(cfg.escape), act, has_prev, held, r_ties,
                                   r_eps, r_act, float(cfg.epsilon), prev_s, prev_k, hold,
                                   r_goal, r_coll, hc, hold_on is not None)
        res = sim.step(act, copy=False)  # its features are read before the next step
        n_active, n_ended = kernels.after_step(
            active, res.goal, res.ball_out, res.timeout, res.collision, hold, r_goal, r_coll,
            collided, act, ACTION_V, ACTION_PHI, u_prev, ended, REWARD_GOAL,
            float(cfg.reward_collision))
        steps += n_active
        feats = res.features
        if not n_ended:
            continue
        e = np.flatnonzero(ended)
        if hist is not None:
            hist.push(e, prev_s, prev_k, act, r_goal, r_coll)
            hist.finish(e)
            hist.flush(q, cfg)
        elif learn:
            q.update_rows(e, prev_s, prev_k, act, r_goal, r_coll, prev_s, prev_k, True,
                          cfg.alpha, cfg.gamma)
        grow = False
        finished += len(e)
        if on_trial is not None:  # Python scalars in one go (not a numpy scalar per trial)
            for si, gi, ci, sp, di in zip(serial[e].tolist(), res.goal[e].tolist(),
                                          collided[e].tolist(), trial_speed[e].tolist(),
                                          trial_diff[e].tolist()):
                if on_trial(si, gi, ci, sp, di) == "grow":
                    grow = True
        more = max(0, min(len(e), n_trials - started))
        restart, stop = e[:more], e[more:]
        active[stop] = False
        if grow:
            if hist is not None:
                hist.flush(q, cfg, force=True)
                hist.drop()  # running trials' histories hold the old keeper codes
            q.grow_keeper()
            hp = hold_params(q, hold_on)
            coder.keeper_dim = q.keeper_dim
            has_prev[:] = False
        if len(restart):
            sp, d_now = speed(), difficulty()
            loop_kernels.restart_rows(restart, started, serial, trial_speed, float(sp), trial_diff,
                                 float(d_now), u_prev, act, has_prev, collided, hold, mask)
            started += more
            sim.set_keeper_speed(sp, mask=mask)
            feats = sim.reset(mask=mask, difficulty=d_now, copy=False)
            coder.reset(mask)
    if hist is not None:
        hist.flush(q, cfg, force=True)
    return steps


def _hold_on(hold_on, q: ModularQ) -> dict | None:
    """``cfg.hold_on`` checked and stored as given (objects left out keep all their
    components, also after the keeper's axis grows)."""
    check_hold_on(hold_on, q)
    return None if hold_on is None else {o: int(v) for o, v in hold_on.items()}


def train(models: dict, quantiser: Quantiser, cfg: TrainConfig, progress=None,
          eval_trials: int = 2000) -> TrainResult:
    """One training run (see the module docstring). ``progress(row)`` is called per bin."""
    check_dim(cfg.dim, models["keeper"].order)
    t0 = time.perf_counter()
    rng = np.random.default_rng(cfg.seed)
    if cfg.learner not in ("modular", "plain"):
        raise ValueError(f"learner must be 'modular' or 'plain', got {cfg.learner!r}")
    q = ModularQ(models["ball"].order, models["goal"].order, cfg.dim,
                 margin=cfg.conflict_margin, plain=cfg.learner == "plain")
    policy = LearnedPolicy(models, quantiser, q, cfg.hold_cap,
                           {"mode": cfg.mode, "seed": cfg.seed,
                            "escape": bool(cfg.escape or cfg.eval_escape),
                            "pocket": bool(cfg.pocket), "keeper": cfg.keeper,
                            "profile": cfg.profile,
                            "hold_on": _hold_on(cfg.hold_on, q)})
    sched = ComplexityScheduler(cfg.mode, cfg.dim, models["keeper"].order, cfg.speed,
                                max_speed=cfg.max_speed, **cfg.scheduler)
    lem = EasyMissions(tuple(cfg.lem_levels), max_trials=cfg.lem_max_trials) if cfg.lem else None
    if cfg.alpha_end is not None and not 0.0 <= cfg.alpha_end <= 1.0:
        raise ValueError(f"alpha_end must be in [0, 1], got {cfg.alpha_end}")
    run_cfg = replace(cfg)  #: what run_trials reads; its alpha follows the schedule
    bins = _Bins()
    evals: list[dict] = []
    n_done = [0]
    fall = [0, cfg.alpha_span or cfg.trials]  #: (trial the learning rate's fall began, span)
    eval_wall = [0.0]
    best: list = [-1.0, None]  #: (success, ModularQ) of the best periodic evaluation

    def on_trial(serial, success, collided, speed, difficulty):
        n_done[0] += 1
        if cfg.alpha_end is not None:
            run_cfg.alpha = cfg.alpha + (cfg.alpha_end - cfg.alpha) * min(
                1.0, (n_done[0] - fall[0]) / max(fall[1], 1))
        if cfg.eval_every and n_done[0] % cfg.eval_every == 0:
            te = time.perf_counter()
            ev = evaluate(policy, cfg.eval_trials, speed=sched.speed,
                          seed=cfg.seed + 1000 + n_done[0], epsilon=cfg.epsilon)
            evals.append({"trial": n_done[0], **ev})
            if cfg.keep_best and ev["success"] > best[0]:
                best[0], best[1] = ev["success"], copy.deepcopy(q)
            eval_wall[0] += time.perf_counter() - te
        rows = bins.add(serial, success, collided, speed, q.keeper_dim, difficulty)
        if progress is not None:
            for row in rows:
                progress(row)
        return "grow" if "grow" in in_start_order.add(serial, serial, success, speed,
                                                       difficulty) else None

    def schedule(serial, success, speed, difficulty):
        # Changes are logged at the run's trial count in start order (serial + 1 trials have
        # then finished), the count the bins use.
        if lem is not None and not lem.done:
            if difficulty == lem.difficulty:  # trials started before a change do not count
                lem.record(success, trial=serial + 1)
            return None
        if speed != sched.speed or (lem is not None and difficulty != lem.difficulty):
            return None
        ch = sched.record(success, trial=serial + 1)
        if ch is not None and cfg.alpha_restart:
            fall[0] = n_done[0]
            fall[1] = cfg.alpha_span or max(cfg.trials - n_done[0], 1)
        if ch is not None and ch.reason == "stuck->axis":
            if not cfg.carry_values:
                q.reset_values()
            return "grow"
        return None

    in_start_order = StartOrder(schedule)
    sim = FastSim(cfg.batch, seed=int(rng.integers(2**31)), pocket=cfg.pocket, keeper=cfg.keeper)
    coder = StateCoder(models, quantiser, cfg.dim, cfg.batch)
    steps = run_trials(policy, sim, coder, cfg.trials, rng, run_cfg, True, on_trial,
                       difficulty=lambda: lem.difficulty if lem else 1.0,
                       speed=lambda: sched.speed)
    wall = time.perf_counter() - t0 - eval_wall[0]  # training only
    policy.meta.update({"speed": sched.speed, "trials": cfg.trials})
    if cfg.keep_best and best[1] is not None:
        policy.q = best[1]
        policy.meta["kept_snapshot"] = {"trial": next(e["trial"] for e in evals
                                                      if e["success"] == best[0]),
                                        "success": best[0]}
    evaluation = evaluate(policy, eval_trials, speed=sched.speed, seed=cfg.seed + 1,
                          epsilon=cfg.epsilon) if eval_trials else {}
    return TrainResult(asdict(cfg), bins.rows, [asdict(c) for c in sched.changes],
                     lem.changes if lem else [], evaluation, wall, steps, policy, evals)


def evaluate(policy: LearnedPolicy, n_trials: int, speed: float = 0.0, seed: int = 0,
             epsilon: float = EPSILON, batch: int = 1024, difficulty: float = 1.0,
             escape: bool | None = None) -> dict:
    """Frozen-policy success and collision rates from the given start distribution.

    ``escape`` (default: the policy's ``meta["escape"]``, False if absent) applies the
    hold-cap escape of :func:`learning.qlearning.escape_values` when acting. The world is
    the one the policy was trained in (``meta["pocket"]``, flat bumper if absent).
    """
    if escape is None:
        escape = bool(policy.meta.get("escape", False))
    cfg = TrainConfig(epsilon=epsilon, hold_cap=policy.hold_cap, escape=escape)
    rng = np.random.default_rng(seed)
    outcomes = []
    batch = min(batch, n_trials)
    sim = FastSim(batch, seed=int(rng.integers(2**31)),
                  pocket=bool(policy.meta.get("pocket", False)),
                  keeper=str(policy.meta.get("keeper", "box")))
    coder = policy.coder(batch)
    run_trials(policy, sim, coder, n_trials, rng, cfg, False,
               lambda i, s, c, sp, di: outcomes.append((s, c)), difficulty=lambda: difficulty,
               speed=lambda: speed)
    arr = np.array(outcomes, float)
    return {"trials": n_trials, "speed": speed, "epsilon": epsilon, "difficulty": difficulty,
            "escape": escape, "success": float(arr[:, 0].mean()),
            "collision": float(arr[:, 1].mean())}


# --- model folder ------------------------------------------------------------------------------
def save_model(folder, models: dict, quantiser: Quantiser) -> Path:
    """Write ``ball.npz``, ``goal.npz``, ``keeper.npz`` (CVA models) and ``quantiser.npz``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for obj, m in models.items():
        m.save(folder / f"{obj}.npz")
    np.savez(folder / "quantiser.npz", **quantiser.to_arrays())
    return folder


def load_model(folder) -> tuple[dict, Quantiser]:
    """Read a model folder written by :func:`save_model` (clear error when incomplete)."""
    from learning.policy import PolicyError, load_models

    folder = Path(folder)
    models = load_models(folder)
    qpath = folder / "quantiser.npz"
    if not qpath.is_file():
        raise PolicyError(f"model folder {folder} has no quantiser.npz (the thresholds are "
                          "stored with the model); rebuild it with `soccerbot train --identify`")
    with np.load(qpath) as z:
        quantiser = Quantiser.from_arrays({k: z[k] for k in z.files})
    for obj in OBJECTS:
        if quantiser.dims().get(obj) != models[obj].order:
            raise PolicyError(f"{qpath}: the quantiser has {quantiser.dims().get(obj)} {obj} "
                              f"components but the model {models[obj].order}; rebuild it")
    return models, quantiser
