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


@pytest.fixture(scope="module")
def pocket_model():
    from learning.train import build_model

    return build_model(seed=0, n_trials=600, starts="mixed", thresholds="kmeans", pocket=True,
                       keeper="guard")


def test_expert_table_holds_one_action_per_met_state_and_scores_near_the_expert(pocket_model):
    """The expert tabulated on the learner's discrete state: one greedy action in every state
    the expert met, nothing elsewhere; acted on like a learned policy it keeps most of the
    expert's success and far more than an empty table."""
    from learning.baselines import TABLE_KEEPER_DIM, expert_table
    from learning.modular import ModularQ
    from learning.policy import LearnedPolicy
    from learning.train import evaluate

    models, quantiser = pocket_model
    table = expert_table(models, quantiser, (0.0, 0.4), 400, seed=1, pocket=True,
                         keeper="guard")
    q = table.q
    assert q.plain and q.keeper_dim == TABLE_KEEPER_DIM
    met = q.q_comb.sum(1) > 0
    assert 0 < met.sum() < len(met)
    assert np.all(q.q_comb[met].max(1) == 1.0) and np.all(q.q_comb[met].sum(1) == 1.0)
    assert np.all(q.q_comb[~met] == 0.0)
    assert table.meta["hold_on"] is None and table.meta["pocket"] is True
    got = evaluate(table, 400, speed=0.0, seed=5, epsilon=0.0)["success"]
    empty = LearnedPolicy(models, quantiser, ModularQ(models["ball"].order,
                                                      models["goal"].order, 1, plain=True),
                          20, dict(table.meta))
    none = evaluate(empty, 400, speed=0.0, seed=5, epsilon=0.0)["success"]
    expert = evaluate_controller("expert", 400, seed=5, pocket=True, keeper="guard")["success"]
    assert got > none + 0.3 and got > 0.6 * expert


def test_expert_table_takes_the_learners_hold_rule_and_checks_it(pocket_model):
    from learning.baselines import expert_table

    models, quantiser = pocket_model
    rule = {"ball": 1, "goal": 2, "keeper": 1}
    table = expert_table(models, quantiser, (0.0,), 50, pocket=True, keeper="guard",
                         hold_on=rule)
    assert table.meta["hold_on"] == rule
    with pytest.raises(ValueError, match="hold_on: unknown object"):
        expert_table(models, quantiser, (0.0,), 50, hold_on={"bal": 1})
    with pytest.raises(ValueError, match="trials must be >= 1"):
        expert_table(models, quantiser, (0.0,), 0)


def test_a_table_baseline_without_the_seeds_model_is_a_clear_error():
    from learning.profile import Profile
    from learning.reproduce.adapter import baseline_run
    from learning.reproduce.plan import EvalPlan

    with pytest.raises(ValueError, match="needs the seed's model files"):
        baseline_run(0, Profile.load("best").to_dict(), EvalPlan((0.0,), 10),
                     ("expert-table",))
