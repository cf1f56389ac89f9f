"""CVA: bad input gives clear errors or a regularisation warning."""

from __future__ import annotations

import numpy as np
import pytest

from learning import cva
from learning import testing as cs


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    sys = cs.random_system(3, 2, 3, rng)
    return cs.make_trials(sys, 2, 500, rng)


def test_nan_is_rejected_with_position(data):
    us, ys = data
    ys[1][17, 2] = np.nan
    with pytest.raises(ValueError, match=r"trial 1: outputs contain NaN/inf .*sample 17"):
        cva.identify(us, ys, lag=3)


def test_inf_in_inputs_is_rejected(data):
    us, ys = data
    us[0][3, 0] = np.inf
    with pytest.raises(ValueError, match="inputs contain NaN/inf"):
        cva.identify(us, ys, lag=3)


def test_mismatched_lengths_are_rejected(data):
    us, ys = data
    with pytest.raises(ValueError, match="same length"):
        cva.identify([us[0][:-1]], [ys[0]], lag=3)
    with pytest.raises(ValueError, match="input trials"):
        cva.identify(us, ys[:1], lag=3)


def test_mismatched_channel_counts_are_rejected(data):
    us, ys = data
    with pytest.raises(ValueError, match="channel counts"):
        cva.identify(us, [ys[0], ys[1][:, :2]], lag=3)


def test_too_few_samples_for_lag(data):
    us, ys = data
    with pytest.raises(ValueError, match="smaller lag"):
        cva.identify([u[:40] for u in us], [y[:40] for y in ys], lag=10)


def test_short_trials_are_skipped_with_warning(data):
    us, ys = data
    with pytest.warns(cva.CvaWarning, match="shorter than 2\\*lag"):
        cva.identify(us + [us[0][:4]], ys + [ys[0][:4]], lag=3)


def test_constant_channel_warns_and_still_fits(data):
    us, ys = data
    ys = [np.hstack([y, np.full((len(y), 1), 2.5)]) for y in ys]
    with pytest.warns(cva.CvaWarning, match="constant"):
        model = cva.identify(us, ys, lag=3)
    assert np.all(np.isfinite(model.A)) and model.order >= 1


def test_duplicated_channel_warns_rank_deficient(data):
    us, ys = data
    ys = [np.hstack([y, y[:, :1]]) for y in ys]
    with pytest.warns(cva.CvaWarning, match="rank deficient"):
        model = cva.identify(us, ys, lag=3)
    assert np.all(np.isfinite(model.C))


def test_bad_options_are_rejected(data):
    us, ys = data
    with pytest.raises(ValueError, match="criterion"):
        cva.identify(us, ys, lag=3, criterion="bic")
    with pytest.raises(ValueError, match="order must be"):
        cva.identify(us, ys, lag=2, order=50)
