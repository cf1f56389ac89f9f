"""Per-object local predictive models: slices, orders, first-k states, files."""

from __future__ import annotations

import numpy as np
import pytest

from learning import cva
from learning import testing as cs
from learning.local_model import OBJECT_SLICES, LocalPredictiveModel

TRUE_ORDERS = {"ball": 2, "goal": 2, "keeper": 4}


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(5)
    systems = {o: cs.random_system(n, 2, OBJECT_SLICES[o].stop - OBJECT_SLICES[o].start, rng)
               for o, n in TRUE_ORDERS.items()}
    us, fs = [], []
    for _ in range(4):
        u = cs.random_inputs(800, 2, rng)
        f = np.zeros((800, 20))
        for o, sys in systems.items():
            f[:, OBJECT_SLICES[o]] = cs.simulate(sys, u, rng)
        us.append(u)
        fs.append(f)
    return us, fs


@pytest.fixture(scope="module")
def model(data):
    return LocalPredictiveModel.identify(*data, lag=5)


def test_each_object_gets_its_own_true_order(model):
    for obj, n in TRUE_ORDERS.items():
        assert model.order(obj) == n, obj
        assert model.models[obj].n_outputs == OBJECT_SLICES[obj].stop - OBJECT_SLICES[obj].start


def test_first_k_components_are_prefix_of_full_state(model, data):
    us, fs = data
    model.reset()
    for t in range(30):
        model.update(us[0][t], fs[0][t])
    full = model.state("keeper").copy()
    np.testing.assert_array_equal(model.state("keeper", 2), full[:2])
    assert model.projection("keeper", 1).shape == (1, 5 * (2 + 5))
    with pytest.raises(ValueError, match="asked for k=9"):
        model.state("keeper", 9)
    with pytest.raises(ValueError, match="no model"):
        model.state("referee", 1)


def test_save_load_round_trip(model, data, tmp_path):
    us, fs = data
    model.save(tmp_path / "m")
    back = LocalPredictiveModel.load(tmp_path / "m")
    for m in (model, back):
        m.reset()
        for t in range(12):
            m.update(us[1][t], fs[1][t])
    for obj in TRUE_ORDERS:
        np.testing.assert_allclose(back.state(obj), model.state(obj))
        np.testing.assert_allclose(back.predict(obj, us[1][12]), model.predict(obj, us[1][12]))


def test_load_missing_dir_says_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="soccerbot identify"):
        LocalPredictiveModel.load(tmp_path)


def test_wrong_feature_width_rejected(data):
    us, fs = data
    with pytest.raises(ValueError, match=r"\(T, 20\)"):
        LocalPredictiveModel.identify(us, [f[:, :19] for f in fs], lag=3)


def test_models_are_cva_models(model):
    assert all(isinstance(m, cva.CvaModel) for m in model.models.values())
    assert len(model.batch_estimators(3)["ball"].reset()) == 3
