"""The controllers that learn nothing, evaluated as the learned policies are."""

from __future__ import annotations

import numpy as np
import pytest

from learning.baselines import FORWARD, evaluate_controller
from sim.fastsim import FastSim


def test_always_forward_matches_a_hand_computed_rollout():
    """The baseline's figures are those of the simulator driven by "forward" until every
    trial ends, from the starts its seed gives."""
    n, speed, seed = 300, 0.3, 11
    rng = np.random.default_rng(seed)
    sim = FastSim(n, keeper_speed=speed, seed=int(rng.integers(2**31)), pocket=True,
                  keeper="guard")
    goal, hit, done = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    while not done.all():
        res = sim.step(np.full(n, FORWARD))
        goal |= res.goal & ~done
        hit |= res.collision & ~done
        done = res.done
    ev = evaluate_controller("forward", n, speed=speed, seed=seed, pocket=True, keeper="guard")
    assert ev["trials"] == n
    assert ev["success"] == goal.mean() and ev["collision"] == hit.mean()
    assert 0 < ev["collision"] < 1  # the rollout met the keeper: the test measures something


def test_expert_beats_random_and_exploration_costs_it():
    kw = dict(n_trials=200, seed=2, pocket=True, keeper="guard")
    expert = evaluate_controller("expert", **kw)
    assert expert["success"] > 0.4
    assert evaluate_controller("random", **kw)["success"] < 0.05
    assert evaluate_controller("expert", epsilon=1.0, **kw)["success"] < 0.05


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="unknown controller 'greedy'"):
        evaluate_controller("greedy", 10)
    with pytest.raises(ValueError, match="epsilon must be in"):
        evaluate_controller("forward", 10, epsilon=2.0)
