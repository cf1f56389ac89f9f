"""The fast simulator's compiled shortcuts give exactly what their numpy references give: the
start sampler (:mod:`sim.starts_kernel` against :func:`sim.rules._draw_starts` and
:func:`sim.rules.start_is_clear`) and a step's features, where only the running trials are
projected anew."""

import numpy as np
import pytest

from sim.fastsim import FastSim
from sim.projection import project_features
from sim.rules import (
    Starts,
    _clear_compiled,
    _draw_starts,
    _draw_starts_compiled,
    sample_starts,
    start_is_clear,
)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("difficulty", [0.0, 0.1, 0.45, 1.0])
@pytest.mark.parametrize("n", [1, 9, 20_000])
def test_compiled_start_draw_equals_the_numpy_draw_bit_for_bit(difficulty, n):
    r1, r2 = np.random.default_rng(n), np.random.default_rng(n)
    a, b = _draw_starts(r1, n, difficulty), _draw_starts_compiled(r2, n, difficulty)
    for f in Starts.__dataclass_fields__:
        assert same_bits(getattr(a, f), getattr(b, f)), f
    assert r1.random() == r2.random()  # the generator was used the same way
    for pocket in (False, True):
        assert same_bits(start_is_clear(a, pocket), _clear_compiled(a, pocket))


@pytest.mark.parametrize("pocket", [False, True])
def test_compiled_clearance_equals_numpy_near_the_keeper_and_the_ball(pocket):
    rng = np.random.default_rng(3)
    n = 100_000  # learners all around the keeper, balls on and off their rectangles
    kx, ky = rng.uniform(1.5, 3.0, n), rng.uniform(-1.0, 1.0, n)
    s = Starts(kx + rng.uniform(-0.8, 0.8, n), ky + rng.uniform(-0.8, 0.8, n),
               rng.uniform(-4, 4, n), kx + rng.uniform(-1, 1, n), ky + rng.uniform(-1, 1, n),
               kx, ky, rng.uniform(-4, 4, n))
    want = start_is_clear(s, pocket)
    assert 0.2 < want.mean() < 0.9  # both outcomes are exercised
    assert same_bits(want, _clear_compiled(s, pocket))


@pytest.mark.parametrize("pocket", [False, True])
def test_sample_starts_is_the_numpy_sampler_with_its_redraws(pocket):
    """The sampler with the compiled parts against the same loop on the numpy references."""
    rng = np.random.default_rng(7)
    got = sample_starts(np.random.default_rng(7), 5000, difficulty=1.0, pocket=pocket)
    want = _draw_starts(rng, 5000, 1.0)
    bad = np.flatnonzero(~start_is_clear(want, pocket))
    assert len(bad)  # redraws happen
    while len(bad):
        r = _draw_starts(rng, len(bad), 1.0)
        for f in Starts.__dataclass_fields__:
            getattr(want, f)[bad] = getattr(r, f)
        bad = bad[~start_is_clear(r, pocket)]
    for f in Starts.__dataclass_fields__:
        assert same_bits(getattr(got, f), getattr(want, f)), f


def test_step_features_of_finished_trials_equal_a_fresh_projection():
    sim = FastSim(400, keeper_speed=0.7, seed=2, pocket=True, keeper="guard")
    rng = np.random.default_rng(4)
    finished = 0
    for t in range(400):
        res = sim.step(rng.integers(0, 7, sim.n))
        p = sim.poses()
        want = np.concatenate(project_features(
            sim.camera, p["learner"][:, 0], p["learner"][:, 1], p["learner"][:, 2],
            p["ball"][:, 0], p["ball"][:, 1], p["keeper"][:, 0], p["keeper"][:, 1],
            p["keeper"][:, 2]), axis=1)
        assert same_bits(res.features, want)
        finished = max(finished, int(res.done.sum()))
        if t % 50 == 0:  # some trials wait finished for a while, others restart
            sim.reset(mask=res.done)
    assert finished > 100


def test_steps_without_features_leave_the_trials_and_later_features_as_with_them():
    rng = np.random.default_rng(8)
    acts = rng.integers(0, 7, (120, 200))
    a, b = (FastSim(200, keeper_speed=0.5, seed=6, pocket=True, keeper="guard")
            for _ in range(2))
    for t, act in enumerate(acts):
        look = t % 3 == 0
        ra, rb = a.step(act), b.step(act, features=look)
        assert (rb.features is None) == (not look)
        for f in ("goal", "ball_out", "timeout", "collision", "done", "steps"):
            assert same_bits(getattr(ra, f), getattr(rb, f)), f
        if look:
            assert same_bits(ra.features, rb.features)
        if t % 40 == 39:
            assert same_bits(a.reset(mask=ra.done), b.reset(mask=rb.done))
