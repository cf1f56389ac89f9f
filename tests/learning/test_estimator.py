"""Online state estimators against the model's own definition x = J p."""

from __future__ import annotations

import numpy as np
import pytest

from learning import cva
from learning import testing as cs
from learning.estimator import BatchStateEstimator, StateEstimator


@pytest.fixture(scope="module")
def model_and_data():
    rng = np.random.default_rng(1)
    sys = cs.random_system(4, 2, 5, rng)
    us, ys = cs.make_trials(sys, 3, 800, rng)
    return cva.identify(us, ys, lag=4), us[0], ys[0]


def _past(model, u, y, t):
    """p(t+1) = [u(t..t-l+1), y(t..t-l+1)] scaled."""
    sc, l = model.scaling, model.lag
    return np.concatenate([sc.scale_u(u[t - l + 1:t + 1][::-1]).ravel(),
                           sc.scale_y(y[t - l + 1:t + 1][::-1]).ravel()])


def test_state_equals_past_projection_after_warm_up(model_and_data):
    model, u, y = model_and_data
    est = StateEstimator(model)
    for t in range(60):
        x = est.update(u[t], y[t])
        if t >= model.lag - 1:
            np.testing.assert_allclose(x, model.past_to_state @ _past(model, u, y, t),
                                       atol=1e-10)


def test_reset_fills_past_with_rest_values(model_and_data):
    model, u, y = model_and_data
    est = StateEstimator(model)
    for t in range(7):
        est.update(u[t], y[t])
    x0 = est.reset(u0=np.zeros(2), y0=y[0]).copy()
    rest_u = np.zeros((model.lag, 2))
    rest_y = np.tile(y[0], (model.lag, 1))
    np.testing.assert_allclose(x0, model.past_to_state @ _past(model, rest_u, rest_y,
                                                               model.lag - 1), atol=1e-10)


def test_predict_matches_model_output_equation(model_and_data):
    model, u, y = model_and_data
    est = StateEstimator(model)
    for t in range(20):
        x = est.update(u[t], y[t]).copy()
    sc = model.scaling
    expect = sc.unscale_y(model.C @ x + model.D @ sc.scale_u(u[20]))
    np.testing.assert_allclose(est.predict(u[20]), expect, atol=1e-10)


def test_one_step_prediction_beats_mean(model_and_data):
    model, u, y = model_and_data
    est = StateEstimator(model)
    err = []
    for t in range(len(u) - 1):
        est.update(u[t], y[t])
        if t > 20:
            err.append(est.predict(u[t + 1]) - y[t + 1])
    err = np.array(err)
    assert np.mean(err**2) < 0.5 * np.mean((y - y.mean(0)) ** 2)


def test_batch_matches_single_streams_with_partial_reset(model_and_data):
    model, u, y = model_and_data
    b = BatchStateEstimator(model, 3)
    singles = [StateEstimator(model) for _ in range(3)]
    offsets = [0, 100, 200]
    for t in range(30):
        if t == 13:
            b.reset(mask=np.array([False, True, False]))
            singles[1].reset()
        ub = np.stack([u[o + t] for o in offsets])
        yb = np.stack([y[o + t] for o in offsets])
        xb = b.update(ub, yb)
        for k, s in enumerate(singles):
            np.testing.assert_allclose(xb[k], s.update(ub[k], yb[k]), atol=1e-10)
    np.testing.assert_allclose(b.predict(ub)[2], singles[2].predict(ub[2]), atol=1e-10)


def test_bad_shapes_are_rejected(model_and_data):
    model, _, _ = model_and_data
    with pytest.raises(ValueError, match="batch"):
        BatchStateEstimator(model, 0)
    with pytest.raises(ValueError, match="y0"):
        StateEstimator(model).reset(y0=np.zeros(3))
