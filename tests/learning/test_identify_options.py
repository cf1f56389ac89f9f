"""build_model's identification options and the pocket world through train/evaluate."""

import numpy as np
import pytest

from learning.train import TrainConfig, build_model, evaluate, train


@pytest.fixture(scope="module")
def mixed_model():
    return build_model(seed=0, n_trials=96, steps=150, starts="mixed", thresholds="kmeans",
                       pocket=True)


def test_mixed_identification_keeps_the_orders_and_fits_kmeans_thresholds(mixed_model):
    models, quantiser = mixed_model
    for obj, th in quantiser.thresholds.items():
        assert th.shape == (models[obj].order, 2)
        assert np.all(th[:, 0] <= th[:, 1])
    full_models, full_q = build_model(seed=0, n_trials=96, steps=150)
    assert any(not np.allclose(quantiser.thresholds[o], full_q.thresholds[o])
               for o in quantiser.thresholds if o in full_q.thresholds)


def test_build_model_rejects_unknown_starts_and_rules():
    with pytest.raises(ValueError, match="identification starts 'easy'"):
        build_model(n_trials=6, steps=40, starts="easy")
    with pytest.raises(ValueError, match="threshold rule 'median'"):
        build_model(seed=0, n_trials=96, steps=150, thresholds="median")
    with pytest.raises(ValueError, match="one exploration trial per start level"):
        build_model(n_trials=2, steps=40, starts="mixed")


def test_a_pocket_run_is_evaluated_in_the_pocket_world(mixed_model):
    cfg = TrainConfig(trials=200, max_speed=0.0, batch=100, lem_levels=(0.0,), pocket=True)
    res = train(*mixed_model, cfg, eval_trials=0)
    assert res.policy.meta["pocket"] is True
    flat = dict(res.policy.meta, pocket=False)
    ev_pocket = evaluate(res.policy, 200, difficulty=0.0, seed=3)
    res.policy.meta = flat
    ev_flat = evaluate(res.policy, 200, difficulty=0.0, seed=3)
    assert ev_pocket != ev_flat  # same seed and table, another world
