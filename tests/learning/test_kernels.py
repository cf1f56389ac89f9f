"""Oracles for learning.kernels: each kernel against the numpy code it replaced."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from learning import cva
from learning import testing as cs
from learning.modular import ModularQ
from learning.policy import FEATURE_SLICES, OBJECTS, StateCoder
from learning.qlearning import epsilon_greedy, escape_values, lambda_returns
from learning.quantiser import LostTracker, Quantiser
from learning.train import TrainConfig, _Histories

B = 64
ORDERS = {"ball": 4, "goal": 2, "keeper": 4}


@pytest.fixture(scope="module")
def models():
    rng = np.random.default_rng(7)
    out = {}
    for obj in OBJECTS:
        q = FEATURE_SLICES[obj].stop - FEATURE_SLICES[obj].start
        sys = cs.random_system(ORDERS[obj], 2, q, rng)
        us, ys = cs.make_trials(sys, 2, 400, rng)
        out[obj] = cva.identify(us, ys, lag=3, order=ORDERS[obj])
    return out


class _NumpyEstimator:
    """The batched estimator as it was in numpy (BLAS products), the oracle."""

    def __init__(self, est):
        self.e = est  # a BatchStateEstimator, for its folded matrices only
        self.buf = np.empty((B, 2 * est.l, est.m + est.q))
        self.x = np.empty((B, est.n))
        self.i = 0

    def state(self):
        win = self.buf[:, self.i:self.i + self.e.l].reshape(B, -1)
        self.x = win @ self.e._w.T - self.e._c
        return self.x

    def reset(self, mask):
        self.buf[mask] = self.e._default
        if mask.all():
            self.i = 0
        return self.state()

    def predict(self, u):
        return self.x @ self.e._cy.T + u @ self.e._dy.T + self.e._yoff

    def update(self, u, y):
        i, l, m = self.i, self.e.l, self.e.m
        self.buf[:, i, :m], self.buf[:, i, m:] = u, y
        self.buf[:, i + l] = self.buf[:, i]
        self.i = i + 1 if i + 1 < l else 0
        return self.state()


def test_state_coder_kernel_matches_numpy_pipeline_with_lost_objects_and_resets(models):
    rng = np.random.default_rng(3)
    th = {o: np.sort(rng.normal(0, 1.0, (ORDERS[o], 2)), axis=1) for o in OBJECTS}
    quant = Quantiser(th)
    coder = StateCoder(models, quant, 3, B)
    ref = {o: _NumpyEstimator(coder.est[o]) for o in OBJECTS}
    lost_ref = {o: LostTracker(B) for o in OBJECTS}
    for o in OBJECTS:
        ref[o].reset(np.ones(B, bool))
    codes_seen = set()
    for t in range(60):
        if t % 13 == 5:
            mask = rng.random(B) < 0.3
            coder.reset(mask)
            for o in OBJECTS:
                ref[o].reset(mask)
                lost_ref[o].reset(mask)
        u = rng.integers(-1, 2, (B, 2)).astype(float)
        f = rng.normal(0, 1, (B, 20))
        for o in OBJECTS:  # each object out of view in ~30 % of the rows
            f[:, FEATURE_SLICES[o].start] = np.where(rng.random(B) < 0.3, 0.0,
                                                     rng.uniform(0.1, 1, B))
        xs, lost = coder.states(u, f)
        codes = (quant.code("ball", xs["ball"], lost["ball"]),
                 quant.code("goal", xs["goal"], lost["goal"]),
                 quant.code("keeper", xs["keeper"][:, :3], lost["keeper"]))
        for o, code in zip(OBJECTS, codes):
            y = f[:, FEATURE_SLICES[o]]
            vis = y[:, 0] > 0
            y = np.where(vis[:, None], y, ref[o].predict(u))
            x = ref[o].update(u, y)
            lo = lost_ref[o].update(vis, y[:, 1])
            np.testing.assert_allclose(xs[o], x, rtol=0, atol=1e-9)
            assert np.array_equal(lost[o], lo)
            k = 3 if o == "keeper" else ORDERS[o]
            assert np.array_equal(code, quant.code(o, x[:, :k], lo))
            assert np.array_equal(coder._code[o], code)
            codes_seen.update(code.tolist())
    assert len(codes_seen) > 20  # the random thresholds split the states


def _tables(rng):
    q = ModularQ(2, 1, 2)
    for t in (q.q_shoot, q.q_avoid, q.q_comb):
        t[:] = rng.normal(0, 0.3, t.shape).round(1)  # rounding makes ties
    q.relearn[:] = rng.random(q.relearn.shape) < 0.3
    return q


@pytest.mark.parametrize("escape", [False, True])
def test_decision_kernels_match_modular_q_and_epsilon_greedy(escape):
    from learning import kernels

    rng = np.random.default_rng(11)
    q = _tables(rng)
    q_ref = copy.deepcopy(q)
    before = q.relearn.copy()
    n = 300
    shoot = rng.integers(0, q.n_ball * q.n_goal, n)
    k = rng.integers(0, q.n_keeper, n)
    comb = q.comb_state(shoot, k)
    act = rng.integers(0, q.n_actions, n)
    held = np.where(rng.random(n) < 0.5, comb, -1)
    has_prev = rng.random(n) < 0.8
    d = np.flatnonzero(rng.random(n) < 0.7)
    # reference: the numpy path run_trials used
    q_ref.mark_conflicts(shoot[d], k[d])
    values = q_ref.action_values(shoot[d], k[d])
    if escape:
        values = escape_values(values, act[d], has_prev[d] & (comb[d] == held[d]))
    want = epsilon_greedy(values, np.random.default_rng(5), 0.3)
    # kernels, same draws
    r = np.random.default_rng(5)
    r_ties, r_eps = r.random((len(d), q.n_actions)), r.random(len(d))
    r_act = r.integers(0, q.n_actions, len(d))
    kernels.mark_conflicts(d, shoot, k, comb, q.q_shoot, q.q_avoid, q.q_comb, q.relearn,
                           q.margin)
    got, hp, hd = act.copy(), has_prev.copy(), held.copy()
    ps, pk, hold = np.full(n, -5), np.full(n, -5), np.full(n, 9)
    rg, rc = np.ones(n), np.ones(n)
    kernels.choose_actions(d, shoot, k, comb, q.q_shoot, q.q_avoid, q.q_comb, q.relearn,
                           escape, got, hp, hd, r_ties, r_eps, r_act, 0.3, ps, pk, hold, rg,
                           rc, comb, False)
    assert np.array_equal(got[d], want)
    assert np.array_equal(ps[d], shoot[d]) and np.array_equal(pk[d], k[d])
    assert np.array_equal(hd[d], comb[d]) and hp[d].all() and not hold[d].any()
    assert not rg[d].any() and not rc[d].any()
    rest = np.setdiff1d(np.arange(n), d)
    assert (ps[rest] == -5).all() and (hold[rest] == 9).all() and np.array_equal(got[rest],
                                                                                 act[rest])
    assert np.array_equal(q.relearn, q_ref.relearn)
    assert np.array_equal(q.q_comb, q_ref.q_comb)
    assert (q.relearn & ~before).any()  # the case has new conflicts


def _old_flush(q, pending, cfg):
    """The numpy flush of learning.train._Histories as it was."""
    lengths = np.array([len(h) for h in pending])
    h = np.zeros((len(lengths), lengths.max(), 5))
    for j, tr in enumerate(pending):
        h[j, :len(tr)] = tr
    s, k, a = (h[..., c].astype(np.int64) for c in range(3))
    ns, nk = np.roll(s, -1, axis=1), np.roll(k, -1, axis=1)
    vs, va, vc = (v.reshape(s.shape) for v in q.next_values(ns.ravel(), nk.ravel(),
                                                              s.ravel(), k.ravel()))
    gs = lambda_returns(h[..., 3], vs, lengths, cfg.gamma, cfg.lam)
    ga = lambda_returns(h[..., 4], va, lengths, cfg.gamma, cfg.lam)
    gc = lambda_returns(h[..., 3] + h[..., 4], vc, lengths, cfg.gamma, cfg.lam)
    inside = np.arange(s.shape[1])[None, :] < lengths[:, None]
    q.update_targets(s[inside], k[inside], a[inside], gs[inside], ga[inside], gc[inside],
                     cfg.alpha)


@pytest.mark.parametrize("lam", [0.0, 0.8, 1.0])
def test_history_kernels_give_the_numpy_lambda_return_update(lam):
    rng = np.random.default_rng(int(lam * 10))
    q = _tables(rng)
    q_ref = copy.deepcopy(q)
    cfg = TrainConfig(lam=lam, alpha=0.1)
    n = 40
    hist = _Histories(n, 400, chunk=10**9)  # never full; flushed by hand below
    pending = []
    open_rows = [[] for _ in range(n)]
    for _ in range(200):
        rows = np.flatnonzero(rng.random(n) < 0.5)
        ps = rng.integers(0, q.n_ball * q.n_goal, n)
        pk = rng.integers(0, q.n_keeper, n)
        pa = rng.integers(0, q.n_actions, n)
        rg = np.where(rng.random(n) < 0.1, 1.0, 0.0)
        rc = np.where(rng.random(n) < 0.1, -0.3, 0.0)
        hist.push(rows, ps, pk, pa, rg, rc)
        for b in rows:
            open_rows[b].append([ps[b], pk[b], pa[b], rg[b], rc[b]])
        end = np.flatnonzero(rng.random(n) < 0.1)
        hist.finish(end)
        for b in end:
            if open_rows[b]:
                pending.append(np.array(open_rows[b], float))
            open_rows[b] = []
    assert hist.pending_n == len(pending) > 50
    hist.flush(q, cfg, force=True)
    _old_flush(q_ref, pending, cfg)
    for name in ("q_shoot", "q_avoid", "q_comb"):
        assert np.array_equal(getattr(q, name), getattr(q_ref, name)), name
    assert not np.array_equal(q.q_shoot, _tables(np.random.default_rng(int(lam * 10))).q_shoot)


def test_partial_reset_state_equals_full_recompute_bit_for_bit(models):
    from learning.estimator import BatchStateEstimator

    rng = np.random.default_rng(2)
    est = BatchStateEstimator(models["goal"], B)
    for _ in range(4):
        est.update(rng.normal(size=(B, 2)), rng.normal(size=(B, est.q)))
    x = est.reset(mask=rng.random(B) < 0.5).copy()  # per-stream path for the reset rows
    assert np.array_equal(x, est._state())  # the all-stream path


def test_batched_update_kernel_equals_numpy_unique_bincount_bit_for_bit():
    from learning.qlearning import batched_update, batched_update_numpy

    rng = np.random.default_rng(4)
    for alpha in (0.02, 0.05, 0.3, 1.0):
        q = rng.normal(size=(50, 7))
        ref = q.copy()
        s = rng.integers(0, 50, 3000)  # many repeats per entry, up to dozens
        a = rng.integers(0, 7, 3000)
        t = rng.normal(size=3000)
        batched_update(q, s, a, t, alpha)
        batched_update_numpy(ref, s, a, t, alpha)
        assert np.array_equal(q, ref)
    with pytest.raises(IndexError, match="outside the table"):
        batched_update(q, np.array([50]), np.array([0]), np.array([1.0]), 0.1)


@pytest.mark.parametrize("plain", [False, True])
def test_one_step_update_kernel_equals_the_numpy_update(plain):
    rng = np.random.default_rng(7)
    qa, qb = ModularQ(2, 1, 2, plain=plain), ModularQ(2, 1, 2, plain=plain)
    for q in (qa, qb):   # the same start: random values, a third of the states relearning
        r = np.random.default_rng(1)
        q.q_shoot[:] = r.normal(size=q.q_shoot.shape)
        q.q_avoid[:] = r.normal(size=q.q_avoid.shape)
        q.q_comb[:] = r.normal(size=q.q_comb.shape)
        if not plain:
            q.relearn[:] = r.random(q.relearn.shape) < 0.33
    for _ in range(30):
        m = int(rng.integers(1, 400))   # few states: many duplicate (state, action) entries
        args = (rng.integers(0, qa.q_shoot.shape[0], m), rng.integers(0, qa.n_keeper, m),
                rng.integers(0, qa.n_actions, m), rng.choice([0.0, 1.0], m),
                rng.choice([0.0, -0.3], m), rng.integers(0, qa.q_shoot.shape[0], m),
                rng.integers(0, qa.n_keeper, m), rng.random(m) < 0.2)
        qa.update(*args, alpha=0.05, gamma=0.9)
        qb.update_numpy(*args, alpha=0.05, gamma=0.9)
        for name in ("q_shoot", "q_avoid", "q_comb"):
            assert np.array_equal(getattr(qa, name), getattr(qb, name)), name


def test_one_step_update_rejects_indices_outside_the_tables():
    q = ModularQ(1, 1, 1)
    with pytest.raises(IndexError, match="keeper_s outside"):
        q.update([0], [q.n_keeper], [0], [0.0], [0.0], [0], [0], [False])


@pytest.mark.parametrize("terminal", [False, True])
def test_update_of_rows_equals_the_update_of_the_gathered_transitions(terminal):
    rng = np.random.default_rng(8)
    qa, qb = ModularQ(2, 1, 2), ModularQ(2, 1, 2)
    for q in (qa, qb):
        r = np.random.default_rng(2)
        q.q_shoot[:] = r.normal(size=q.q_shoot.shape)
        q.q_avoid[:] = r.normal(size=q.q_avoid.shape)
        q.relearn[:] = r.random(q.relearn.shape) < 0.33
        q.q_comb[:] = r.normal(size=q.q_comb.shape)
    n = 500  # per-trial arrays, a few hundred rows of them (repeats allowed) updated per call
    for _ in range(20):
        per_trial = (rng.integers(0, qa.q_shoot.shape[0], n), rng.integers(0, qa.n_keeper, n),
                     rng.integers(0, qa.n_actions, n), rng.choice([0.0, 1.0], n),
                     rng.choice([0.0, -0.3], n), rng.integers(0, qa.q_shoot.shape[0], n),
                     rng.integers(0, qa.n_keeper, n))
        rows = rng.integers(0, n, int(rng.integers(1, 300)))
        qa.update_rows(rows, *per_trial, terminal, alpha=0.05, gamma=0.9)
        qb.update(*(v[rows] for v in per_trial), np.full(len(rows), terminal), alpha=0.05,
                  gamma=0.9)
        for name in ("q_shoot", "q_avoid", "q_comb"):
            assert np.array_equal(getattr(qa, name), getattr(qb, name)), name
    with pytest.raises(IndexError, match="next_keeper_s outside"):
        bad = list(per_trial)
        bad[6] = np.full(n, qa.n_keeper)
        qa.update_rows(rows, *bad, terminal)
