"""The hold-cap escape departure: a frozen policy does not re-choose a self-looping action."""

import numpy as np
import pytest

from learning.controller import LearnedController
from learning.modular import ModularQ
from learning.policy import LearnedPolicy
from learning.qlearning import escape_values
from learning.train import TrainConfig, build_model, evaluate, train


@pytest.fixture(scope="module")
def model():
    return build_model(seed=0, n_trials=96, steps=150)


def test_escape_values_rule_out_the_held_action_only_where_stuck():
    v = np.array([[3.0, 2.0, 1.0], [3.0, 2.0, 1.0]])
    out = escape_values(v, [0, 0], [True, False])
    assert np.argmax(out, axis=1).tolist() == [1, 0]
    assert np.array_equal(v, [[3.0, 2.0, 1.0], [3.0, 2.0, 1.0]])  # input untouched


def _stop_policy(model, hold_cap, escape):
    models, quantiser = model
    q = ModularQ(models["ball"].order, models["goal"].order, 1)
    q.q_shoot[:, 0] = 1.0   # greedy: stop (does not change the state of a still scene)
    q.q_shoot[:, 1] = 0.5   # next best: forward
    return LearnedPolicy(models, quantiser, q, hold_cap, {"escape": escape})


@pytest.mark.parametrize("escape", [False, True])
def test_controller_leaves_a_self_loop_at_the_hold_cap_only_with_escape(model, escape):
    ctl = LearnedController(_stop_policy(model, 5, escape))
    acts = [ctl.act(np.zeros(20), t) for t in range(12)]  # nothing in view: one state
    assert acts[:5] == [0] * 5
    if escape:
        assert acts[5] == 1 and acts[10] == 0  # alternates at every cap
    else:
        assert set(acts) == {0}


def test_escape_flag_of_the_controller_defaults_to_the_policy_setting(model):
    assert LearnedController(_stop_policy(model, 5, True)).escape
    assert not LearnedController(_stop_policy(model, 5, True), escape=False).escape


def test_keep_best_keeps_the_best_evaluated_snapshot(model):
    models, quantiser = model
    cfg = TrainConfig(trials=300, batch=32, dim=1, max_speed=0.0, lem_levels=(0.0,),
                      eval_every=100, eval_trials=32, keep_best=True)
    res = train(models, quantiser, cfg, eval_trials=0)
    kept = res.policy.meta["kept_snapshot"]
    assert kept["success"] == max(e["success"] for e in res.evals)
    # the kept table scores again what it scored when it was evaluated (same trials)
    again = evaluate(res.policy, cfg.eval_trials, seed=cfg.seed + 1000 + kept["trial"])
    assert again["success"] == kept["success"]


def test_eval_escape_is_stored_for_the_frozen_policy_only(model):
    models, quantiser = model
    cfg = TrainConfig(trials=40, batch=20, dim=1, max_speed=0.0, lem_levels=(0.0,),
                      eval_escape=True)
    res = train(models, quantiser, cfg, eval_trials=0)
    assert res.policy.meta["escape"] and LearnedController(res.policy).escape
    assert not res.config["escape"]
