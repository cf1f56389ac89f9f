"""The hold_on departure: which state's change ends a held action."""

import numpy as np
import pytest

from learning.controller import LearnedController
from learning.modular import ModularQ
from learning.policy import check_hold_on, hold_codes, parse_hold_on
from learning.profile import Profile
from learning.train import TrainConfig, build_model, evaluate, train


def _codes(q, n, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.integers(0, q.n_ball, n), rng.integers(0, q.n_goal, n),
            rng.integers(0, q.n_keeper, n))


def test_hold_codes_with_every_component_are_the_combined_state():
    q = ModularQ(4, 2, 3)
    b, g, k = _codes(q, 500)
    want = q.comb_state(q.shoot_state(b, g), k)
    assert np.array_equal(hold_codes(q, b, g, k, {}), want)
    assert np.array_equal(hold_codes(q, b, g, k, {"ball": 4, "goal": 2, "keeper": 9}), want)


def test_hold_codes_ignore_the_later_components_only():
    q = ModularQ(4, 2, 1)
    b = np.array([0, 26, 27, 81, 82])  # first digit 0, 0, 1; lost left, lost right
    g = np.zeros(5, np.int64)
    k = np.zeros(5, np.int64)
    h = hold_codes(q, b, g, k, {"ball": 1})
    assert h[0] == h[1] and len({h[1], h[2], h[3], h[4]}) == 4


def test_hold_on_is_parsed_and_checked_with_clear_errors():
    assert parse_hold_on("ball=1, goal=2") == {"ball": 1, "goal": 2}
    assert parse_hold_on("") is None
    with pytest.raises(ValueError, match="OBJECT=COUNT"):
        parse_hold_on("ball:1")
    with pytest.raises(ValueError, match="unknown object 'bal'"):
        parse_hold_on("bal=1")
    q = ModularQ(4, 2, 1)
    assert check_hold_on({"ball": 1, "keeper": 3}, q) == {"ball": 1, "goal": 2, "keeper": 1}
    with pytest.raises(ValueError, match=r"hold_on\['goal'\] must be an int >= 0"):
        check_hold_on({"goal": -1}, q)
    with pytest.raises(ValueError, match="unknown object"):
        check_hold_on({"net": 1}, q)


@pytest.fixture(scope="module")
def small_model():
    return build_model(seed=0, n_trials=96, steps=150)


def test_a_policy_trained_with_hold_on_keeps_it_and_decides_less_often(small_model):
    cfg = TrainConfig(trials=200, max_speed=0.0, batch=100, lem_levels=(0.0,),
                      hold_on={"ball": 0, "goal": 0, "keeper": 0})
    res = train(*small_model, cfg, eval_trials=0)
    assert res.policy.meta["hold_on"] == {"ball": 0, "goal": 0, "keeper": 0}
    pol = res.policy
    rng = np.random.default_rng(1)
    pol.q.q_shoot[:] = rng.random(pol.q.q_shoot.shape)  # a new action at (nearly) every decision
    from sim.fastsim import FastSim

    sim = FastSim(1, seed=4)
    f, feats = sim.reset(difficulty=0.0), []
    for _ in range(150):
        feats.append(f[0].copy())
        f = sim.step(rng.integers(0, 7, 1)).features
    switches = {}
    for hold_on in (None, {"ball": 0, "goal": 0, "keeper": 0}):
        pol.meta["hold_on"] = hold_on
        ctl = LearnedController(pol)
        acts = [ctl.act(x, i) for i, x in enumerate(feats)]
        switches[str(hold_on)] = int(np.count_nonzero(np.diff(acts)))
    assert switches[str({"ball": 0, "goal": 0, "keeper": 0})] < switches["None"]
    ev = evaluate(pol, 100, difficulty=0.0, seed=2)  # evaluate reads it from the meta too
    assert 0.0 <= ev["success"] <= 1.0


def test_training_rejects_a_bad_hold_on(small_model):
    with pytest.raises(ValueError, match="unknown object"):
        train(*small_model, TrainConfig(trials=10, hold_on={"wall": 1}), eval_trials=0)


def test_alpha_schedule_changes_the_tables_and_leaves_the_config_alone(small_model):
    base = dict(trials=300, max_speed=0.0, batch=100, lem_levels=(0.0,), seed=1)
    const = train(*small_model, TrainConfig(**base), eval_trials=0)
    cfg = TrainConfig(**base, alpha_end=0.0)
    falling = train(*small_model, cfg, eval_trials=0)
    assert cfg.alpha == 0.05 and falling.config["alpha_end"] == 0.0
    assert not np.array_equal(const.policy.q.q_shoot, falling.policy.q.q_shoot)
    with pytest.raises(ValueError, match="alpha_end must be in"):
        train(*small_model, TrainConfig(**base | {"alpha_end": 2.0}), eval_trials=0)


def test_easy_missions_move_on_after_lem_max_trials(small_model):
    cfg = TrainConfig(trials=500, max_speed=0.0, batch=100, lem_levels=(0.0, 1.0),
                      lem_max_trials=150)
    res = train(*small_model, cfg, eval_trials=0)
    assert res.lem_changes[1] == (150, 1.0)


def test_the_best_profile_learns_to_score_from_the_full_starts_in_a_short_run():
    """What configs/profiles/best.toml promises, cut to 15,000 trials at keeper speed 0: from
    the FULL starts its frozen policy (10 % random actions) scores clearly more than the
    untrained table. Measured on seeds 0-5 (with the earlier 600-trial-guard settings): 47,
    27, 39, 35, 20, 33 % trained against 1 % untrained; the 80,000-trial figures are
    bench_learning's and the reproduction's."""
    prof = Profile.load("best")
    models, quantiser = build_model(seed=0, **prof.identify_kwargs())
    cfg = prof.train_config(1, trials=15_000, max_speed=0.0, lem_max_trials=500)
    res = train(models, quantiser, cfg, eval_trials=0)
    trained = evaluate(res.policy, 500, seed=9)["success"]
    fresh = type(res.policy)(models, quantiser, ModularQ(4, 2, 1), 20, dict(res.policy.meta))
    untrained = evaluate(fresh, 500, seed=9)["success"]
    assert trained > untrained + 0.15
