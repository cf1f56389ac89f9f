import numpy as np
import pytest

from learning.quantiser import (
    LOST_LEFT,
    LOST_RIGHT,
    VISIBLE,
    LostTracker,
    Quantiser,
    bins,
    fit_thresholds,
    grow_code_map,
    leading_code,
    n_codes,
    object_code,
)


def test_thresholds_split_identification_data_into_thirds():
    x = np.random.default_rng(0).normal(size=(3000, 2)) * [1.0, 5.0]
    th = fit_thresholds(x)
    b = bins(x, th)
    for j in range(2):
        frac = np.bincount(b[:, j], minlength=3) / len(x)
        assert np.allclose(frac, 1 / 3, atol=0.01)


def test_bins_at_threshold_edges():
    th = np.array([[-1.0, 1.0]])
    assert bins(np.array([[-1.01], [-1.0], [0.99], [1.0]]), th).ravel().tolist() == [0, 1, 1, 2]


def test_object_code_first_component_most_significant_and_lost_codes():
    th = np.array([[0.0, 1.0], [0.0, 1.0]])
    x = np.array([[2.0, -1.0], [-1.0, 2.0], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    lost = np.array([VISIBLE, VISIBLE, VISIBLE, LOST_LEFT, LOST_RIGHT])
    assert object_code(x, th, lost).tolist() == [6, 2, 4, 9, 10]
    assert n_codes(2) == 11


def test_grow_code_map_children_refine_their_parent():
    m = grow_code_map(1)
    assert m.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 4]
    th = np.array([[0.0, 1.0], [0.0, 1.0]])
    x = np.random.default_rng(1).normal(size=(50, 2))
    assert np.array_equal(m[object_code(x, th)], object_code(x[:, :1], th))


def test_lost_tracker_remembers_last_side():
    t = LostTracker(2)
    assert t.update(np.array([True, True]), np.array([0.5, -0.5])).tolist() == [VISIBLE] * 2
    assert t.update(np.array([False, False]), np.zeros(2)).tolist() == [LOST_RIGHT, LOST_LEFT]


def test_quantiser_rejects_too_many_components_and_unknown_object():
    q = Quantiser({"ball": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="components"):
        q.code("ball", np.zeros((1, 3)))
    with pytest.raises(ValueError, match="no object"):
        q.code("goal", np.zeros((1, 1)))
    with pytest.raises(ValueError, match="samples"):
        fit_thresholds(np.zeros((2, 1)))


def test_quantiser_round_trips_through_arrays():
    q = Quantiser.fit({"ball": np.arange(30.0).reshape(15, 2)})
    q2 = Quantiser.from_arrays(q.to_arrays())
    assert np.array_equal(q2.thresholds["ball"], q.thresholds["ball"])


def test_kmeans_thresholds_give_a_rare_far_cluster_its_own_bin():
    # 90 % of the data in two clusters near 0 and 1, 10 % (the ball on the bumper) near 3:
    # terciles split inside the big clusters, 3-means between the three.
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0.0, 0.1, 450), rng.normal(1.0, 0.1, 450),
                        rng.normal(3.0, 0.1, 100)])[:, None]
    lo, hi = fit_thresholds(x, "kmeans")[0]
    assert 0.3 < lo < 0.7 and 1.5 < hi < 2.5
    assert fit_thresholds(x)[0, 1] < 1.5  # the tercile rule lumps the far cluster in
    b = bins(x, fit_thresholds(x, "kmeans"))
    assert np.bincount(b[:, 0]).tolist() == [450, 450, 100]


def test_fit_thresholds_rejects_an_unknown_rule():
    with pytest.raises(ValueError, match="unknown threshold rule 'median'.*tercile"):
        fit_thresholds(np.zeros((10, 1)), "median")


def test_leading_code_is_the_code_of_the_first_components():
    th = np.array([[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]])
    x = np.random.default_rng(1).normal(size=(200, 3)) * 2
    lost = np.random.default_rng(2).integers(0, 3, 200)
    full = object_code(x, th, lost)
    for keep in (0, 1, 2, 3):
        assert np.array_equal(leading_code(full, 3, keep), object_code(x[:, :keep], th, lost))
    with pytest.raises(ValueError, match="keep must be in 0..3"):
        leading_code(full, 3, 4)
