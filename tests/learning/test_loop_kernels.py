"""The trial loop's compiled shortcuts against the code they stand for: the estimators' sparse
step (only the running trials), the hold codes inside the decision kernel, and the restart
bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from learning import kernels, loop_kernels
from learning.modular import ModularQ
from learning.policy import FEATURE_SLICES, OBJECTS, StateCoder, hold_codes, hold_params
from learning.quantiser import Quantiser
from tests.learning.test_kernels import models  # noqa: F401 (the fixture: synthetic models)

B = 96


def quantiser(models):  # noqa: F811
    rng = np.random.default_rng(1)
    return Quantiser({o: np.sort(rng.normal(0, 1, (models[o].order, 2)), axis=1)
                      for o in OBJECTS})


@pytest.mark.parametrize("share", [0.1, 0.6])
def test_codes_of_the_running_streams_equal_a_full_step_bit_for_bit(models, share):  # noqa: F811
    """Few running streams take the one-by-one path, many the full one; both must give the
    running streams' codes and states of a coder that steps every stream."""
    q = quantiser(models)
    full, part = StateCoder(models, q, 3, B), StateCoder(models, q, 3, B)
    rng = np.random.default_rng(2)
    only = rng.random(B) < share
    for t in range(60):
        f = rng.normal(0, 1, (B, 20))
        for o in OBJECTS:  # objects out of view now and then (predicted, lost codes)
            f[rng.random(B) < 0.3, FEATURE_SLICES[o]] = 0.0
        u = rng.normal(0, 1, (B, 2))
        want = full.codes(u, f)
        got = part.codes(u, f, only)
        for w, g in zip(want, got):
            assert np.array_equal(w[only], g[only])
        for o in OBJECTS:
            a, b = full.est[o].state[only], part.est[o].state[only]
            assert a.tobytes() == b.tobytes()
        if t % 9 == 4:
            m = (rng.random(B) < 0.2)
            full.reset(m)
            part.reset(m)


@pytest.mark.parametrize("hold_on", [{"ball": 1, "goal": 2, "keeper": 1}, {"ball": 0},
                                     {"keeper": 2}])
def test_hold_codes_of_the_decision_kernel_equal_the_numpy_hold_codes(hold_on):
    q = ModularQ(4, 2, 3)
    rng = np.random.default_rng(3)
    bc = rng.integers(0, q.n_ball, B)
    gc = rng.integers(0, q.n_goal, B)
    kc = rng.integers(0, q.n_keeper, B)
    z = np.zeros(B, np.int64)
    hc = np.full(B, -1, np.int64)
    kernels.decision_rows(bc, gc, kc, q.n_goal, q.n_keeper, np.ones(B, bool),
                          np.zeros(B, bool), z.copy(), z.copy(), 20, z.copy(), z.copy(),
                          z.copy(), z.copy(), hc, hold_params(q, hold_on))
    assert np.array_equal(hc, hold_codes(q, bc, gc, kc, hold_on))


def test_restart_bookkeeping_equals_the_numpy_scatters():
    rng = np.random.default_rng(4)
    rows = np.array([3, 17, 40, 41], np.int64)
    arrays = [np.arange(B), rng.random(B), rng.random(B), rng.random((B, 2)),
              rng.integers(0, 7, B), rng.random(B) < 0.5, rng.random(B) < 0.5,
              rng.integers(0, 20, B)]
    want = [a.copy() for a in arrays]
    serial, speed, diff, u_prev, act, has_prev, collided, hold = want
    serial[rows] = 500 + np.arange(len(rows))
    speed[rows], diff[rows] = 0.3, 0.7
    u_prev[rows], act[rows], has_prev[rows], collided[rows], hold[rows] = 0.0, 0, False, False, 0
    mask = rng.random(B) < 0.5
    loop_kernels.restart_rows(rows, 500, arrays[0], arrays[1], 0.3, arrays[2], 0.7, *arrays[3:],
                              mask)
    for a, w in zip(arrays, want):
        assert np.array_equal(a, w)
    assert np.array_equal(np.flatnonzero(mask), rows)
