"""Policy save/load, bad input, the controller, and a short seeded learning run."""

import numpy as np
import pytest

from learning.controller import LearnedController
from learning.modular import ModularQ
from learning.policy import LearnedPolicy, PolicyError, StateCoder, action_codes
from learning.train import TrainConfig, build_model, load_model, save_model, train


@pytest.fixture(scope="module")
def model():
    return build_model(seed=0, n_trials=96, steps=150)


def test_policy_round_trip_and_controller_acts(model, tmp_path):
    models, quantiser = model
    q = ModularQ(models["ball"].order, models["goal"].order, 1)
    q.q_shoot[:, 1] = 1.0   # always forward
    path = LearnedPolicy(models, quantiser, q, 20, {"mode": "fixed"}).save(tmp_path / "p.npz")
    loaded = LearnedPolicy.load(path, models=models)
    assert np.array_equal(loaded.q.q_shoot, q.q_shoot) and loaded.meta["mode"] == "fixed"
    ctl = LearnedController.load(path)
    assert ctl.act(np.zeros(20), 0) == 1


def test_a_new_controller_has_its_kernels_compiled_before_its_first_decision(model, tmp_path):
    import subprocess
    import sys

    models, quantiser = model
    q = ModularQ(models["ball"].order, models["goal"].order, 1)
    path = LearnedPolicy(models, quantiser, q, 20, {"mode": "fixed"}).save(tmp_path / "p.npz")
    probe = (  # a fresh interpreter: nothing compiled by other tests
        "import sys\n"
        "from learning import kernels\n"
        "from learning.controller import LearnedController\n"
        "LearnedController.load(sys.argv[1])\n"
        "print(len(kernels.object_step.signatures))\n")
    out = subprocess.run([sys.executable, "-c", probe, str(path)], capture_output=True,
                         text=True, timeout=300, check=True).stdout
    assert int(out.split()[-1]) >= 1


def test_the_compile_at_construction_leaves_the_controller_at_rest(model):
    models, quantiser = model
    q = ModularQ(models["ball"].order, models["goal"].order, 1)
    q.q_shoot[:] = np.random.default_rng(3).normal(size=q.q_shoot.shape)
    policy = LearnedPolicy(models, quantiser, q, 20, {"mode": "fixed"})
    ctl = LearnedController(policy)
    assert ctl.explain() == {}
    coder = policy.coder(1)  # the same pipeline, never run before
    rng = np.random.default_rng(4)
    for i in range(30):
        f = np.abs(rng.normal(0.2, 0.2, size=20))
        previous = ctl.action
        ctl.act(f, i)
        b, g, k = coder.codes(action_codes([previous]), f[None, :])
        seen = ctl.explain()
        codes = seen["codes"]
        assert (codes["ball"], codes["goal"], codes["keeper"]) == (b[0], g[0], k[0])
        for obj in ("ball", "goal", "keeper"):
            assert np.array_equal(seen["states"][obj]["x"], coder.est[obj].state[0])


def test_model_that_does_not_match_the_policy_is_refused(model, tmp_path):
    models, quantiser = model
    q = ModularQ(models["ball"].order, models["goal"].order, 1)
    path = LearnedPolicy(models, quantiser, q).save(tmp_path / "p.npz")
    other, _ = build_model(seed=1, n_trials=96, steps=150)
    with pytest.raises(PolicyError, match="not the one"):
        LearnedPolicy.load(path, models=other)


def test_missing_files_give_clear_errors(tmp_path, model):
    with pytest.raises(PolicyError, match="does not exist"):
        LearnedPolicy.load(tmp_path / "nope.npz")
    with pytest.raises(PolicyError, match="does not exist"):
        load_model(tmp_path / "nomodel")
    folder = save_model(tmp_path / "m", *model)
    (folder / "quantiser.npz").unlink()
    with pytest.raises(PolicyError, match="quantiser"):
        load_model(folder)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(PolicyError, match="not a soccerbot policy"):
        LearnedPolicy.load(tmp_path / "junk.npz")


@pytest.mark.parametrize("k", [0, 5, 2.5])
def test_dimension_outside_range_is_rejected(model, k):
    models, quantiser = model
    with pytest.raises(ValueError, match="1..4"):
        StateCoder(models, quantiser, k, 4)
    with pytest.raises(ValueError, match="1..4"):
        train(models, quantiser, TrainConfig(dim=k, trials=10))


@pytest.fixture(scope="module")
def full_model():
    """The model needs the full identification data: with 96 or 300 exploration trials the
    learner does not learn (experiments/learner/NOTEBOOK.md)."""
    return build_model(seed=0)


@pytest.fixture(scope="module")
def learning_run(full_model):
    """A short seeded run from the easiest starts at keeper speed 0."""
    models, quantiser = full_model
    cfg = TrainConfig(dim=4, trials=1000, batch=250, seed=3, max_speed=0.0, lem_levels=(0.0,))
    return models, quantiser, train(models, quantiser, cfg, eval_trials=0)


def test_short_run_records_bins_and_learns_values(learning_run):
    res = learning_run[2]
    assert [b["trial"] for b in res.bins] == list(range(100, 1100, 100))
    assert all(0 <= b["success"] <= 1 and 0 <= b["collision"] <= 1 for b in res.bins)
    assert res.changes[0]["reason"] == "start" and res.steps > 800
    assert res.policy.q.q_shoot.max() > 0        # goals were scored and credited
    assert res.policy.q.q_avoid.min() < 0        # collisions were penalised


def _learns_from_easy_starts(models, quantiser, res):
    from learning.train import evaluate

    trained = evaluate(res.policy, 200, seed=9, difficulty=0.0, batch=200)["success"]
    fresh = LearnedPolicy(models, quantiser, ModularQ(models["ball"].order,
                                                      models["goal"].order, 1))
    untrained = evaluate(fresh, 200, seed=9, difficulty=0.0, batch=200)["success"]
    return trained, untrained


def test_short_seeded_lambda_run_learns_to_score_from_easy_starts(full_model):
    """The same loose bound for the lambda-return departure (0.8, alpha 0.02), which still
    learns from the easy starts on the current physics."""
    models, quantiser = full_model
    cfg = TrainConfig(dim=4, trials=1000, batch=250, seed=3, max_speed=0.0, lem_levels=(0.0,),
                      lam=0.8, alpha=0.02)
    res = train(models, quantiser, cfg, eval_trials=0)
    trained, untrained = _learns_from_easy_starts(models, quantiser, res)
    assert trained > untrained + 0.1


def test_lambda_run_whose_learning_rate_falls_to_zero_finishes(full_model):
    """The lambda-return departure with the rate falling to 0 over the run (``alpha_end``
    of the profiles): the last trials' returns are applied at rate 0, i.e. not at all."""
    models, quantiser = full_model
    cfg = TrainConfig(dim=1, trials=300, batch=100, seed=4, max_speed=0.0, lem_levels=(0.0,),
                      lam=0.8, alpha=0.1, alpha_end=0.0)
    res = train(models, quantiser, cfg, eval_trials=0)
    assert len(res.bins) == 3 and res.policy.q.q_shoot.max() > 0   # goals credited


def test_proposed_schedule_raises_the_speed_on_a_learning_run(full_model):
    """The proposed mode on the working learner (criterion, window and patience scaled down
    so that the schedule acts within a short run)."""
    models, quantiser = full_model
    cfg = TrainConfig(mode="proposed", dim=4, trials=1000, batch=250, seed=3, max_speed=0.2,
                      lem_levels=(0.0,), scheduler={"criterion": 0.3, "window": 200,
                                                    "check_every": 50, "patience": 300})
    res = train(models, quantiser, cfg, eval_trials=0)
    raised = [c for c in res.changes if c["reason"] in ("criterion", "stuck")]
    assert raised and raised[0]["speed"] == pytest.approx(0.1)   # steps of 0.1 vmax
    assert max(b["speed"] for b in res.bins) > 0.0   # later trials ran with a moving keeper


def test_lambda_return_departure_and_plain_learner_run_and_credit_goals(full_model):
    models, quantiser = full_model
    cfg = TrainConfig(dim=1, trials=300, batch=100, seed=4, max_speed=0.0, lem_levels=(0.0,),
                      learner="plain", lam=0.8)
    res = train(models, quantiser, cfg, eval_trials=0)
    assert res.policy.q.plain and res.policy.q.q_comb.max() > 0   # goals credited
    assert len(res.bins) == 3
    with pytest.raises(ValueError, match="learner"):
        train(models, quantiser, TrainConfig(trials=10, learner="other"))
