"""CVA identification: order selection, prediction quality, multi-trial handling, I/O."""

from __future__ import annotations

import numpy as np
import pytest

from learning import cva, cva_predict
from learning import testing as cs


def _data(n, q, seed, trials=5, length=1000, noise=0.1):
    rng = np.random.default_rng(seed)
    sys = cs.random_system(n, 2, q, rng, noise_std=noise)
    us, ys = cs.make_trials(sys, trials, length, rng)
    ut, yt = cs.make_trials(sys, 1, 1000, rng)
    return sys, us, ys, ut[0], yt[0]


@pytest.mark.parametrize("n,q", [(4, 4), (8, 10)])
def test_aicc_picks_true_order_on_synthetic_systems(n, q):
    seeds = range(5)
    hits = sum(cva.identify(*_data(n, q, seed)[1:3], lag=5, criterion="aicc").order == n
               for seed in seeds)
    assert hits >= 0.9 * len(seeds)


def test_regression_aicc_is_reported_and_not_below_filter_aicc():
    _, us, ys, _, _ = _data(4, 4, 3)
    model = cva.identify(us, ys, lag=8)
    orders = model.info["orders"]
    assert orders["aicc_regression"] >= orders["aicc"]
    assert np.isfinite(model.aic[1:orders["aicc"] + 1]).all()


def test_default_criterion_picks_true_order_n16_q20():
    _, us, ys, _, _ = _data(16, 20, 1, trials=5, length=2000)
    model = cva.identify(us, ys, lag=5)
    assert model.order == 16
    assert model.info["orders"]["aicc"] == 16


@pytest.mark.parametrize("k", [1, 10])
def test_prediction_error_within_10pct_of_true_kalman_predictor(k):
    for seed in range(3):
        sys, us, ys, ut, yt = _data(6, 6, seed, trials=5, length=1000)
        model = cva.identify(us, ys)
        truth = cs.true_predictor(sys)
        e_model = cva_predict.nrmse(yt, cva_predict.predict_k_step(model, ut, yt, k), burn_in=50)
        e_true = cva_predict.nrmse(yt, cva_predict.predict_k_step(truth, ut, yt, k), burn_in=50)
        assert e_model <= 1.10 * e_true, (seed, e_model, e_true)


def test_states_are_ordered_by_canonical_correlation():
    _, us, ys, _, _ = _data(4, 4, 0)
    model = cva.identify(us, ys, lag=5)
    s = model.canonical_correlations
    assert np.all(np.diff(s) <= 1e-12)
    assert s[3] > 0.5 > s[4]
    assert model.past_to_state.shape == (model.order, model.lag * (2 + 4))


def test_trials_are_not_stitched_together():
    # Two trials of a system whose output jumps between trials: stitching would create a
    # false transition. Identification from the list must equal the moments of each trial
    # added, which concatenation would break.
    _, us, ys, _, _ = _data(2, 2, 3, trials=2, length=400)
    ys = [ys[0] + 5.0, ys[1] - 5.0]
    m_list = cva.compute_moments(us, ys, lag=3)
    m_cat = cva.compute_moments([np.vstack(us)], [np.vstack(ys)], lag=3)
    assert m_list.n_samples == m_cat.n_samples - (2 * 3 - 1)
    assert not np.allclose(m_list.gram, m_cat.gram, atol=1e-3)


def test_knee_caps_aic_when_correlations_have_a_clear_knee():
    s = np.array([0.97, 0.91, 0.89, 0.80, 0.08, 0.07, 0.05])
    # build a fake moments/curve call through the public curve helper
    curves = cva._order_curves(np.eye(2 * 6 + 2 + 4), s, 6, 6, 2, 4, 600_000, 10, 5.0)
    assert curves["orders"]["knee"] == 4
    assert curves["orders"]["aicc_knee"] <= 4


def test_save_load_round_trip(tmp_path):
    _, us, ys, ut, yt = _data(4, 4, 0)
    model = cva.identify(us, ys)
    path = model.save(tmp_path / "m.npz")
    back = cva.CvaModel.load(path)
    for name in ("A", "B", "C", "D", "K", "past_to_state", "canonical_correlations"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert (back.lag, back.order) == (model.lag, model.order)
    assert back.info["orders"] == model.info["orders"]
    np.testing.assert_allclose(cva_predict.predict_k_step(back, ut, yt, 3),
                               cva_predict.predict_k_step(model, ut, yt, 3))


def test_load_rejects_other_versions(tmp_path):
    p = tmp_path / "bad.npz"
    np.savez(p, meta=np.array('{"format": "soccerbot.cva", "version": 99}'))
    with pytest.raises(ValueError, match="version"):
        cva.CvaModel.load(p)


def test_align_actions_shifts_by_one():
    a = np.array([[1, 0], [1, 1], [-1, 0]], float)
    np.testing.assert_array_equal(cva.align_actions(a), [[0, 0], [1, 0], [1, 1]])
