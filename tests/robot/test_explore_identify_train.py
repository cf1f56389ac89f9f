"""The robot's way to a policy, in the pybullet loop: explore and record, identify the models
from the log, train a short run on them, run the learned policy in the loop."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from robot.cli import main
from robot.commands.identify import _loop_trials

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture(scope="module")
def explore_logs(tmp_path_factory):
    """``soccerbot run --controller explore --record DIR/`` on configs/sim.toml: 4 trials of
    12 s from the easy starts, at 10 Hz (one decision a cycle) and 160x120."""
    pytest.importorskip("pybullet", reason="the simulator (sim extra) is not installed")
    from robot.assemble import run_config
    from robot.config import apply_overrides, load_config
    from tests.robot.test_full_loop import easy

    folder = tmp_path_factory.mktemp("explore")
    cfg = easy(load_config(CONFIGS / "sim.toml"), trials=4, record=Path(f"{folder}/logs/"))
    cfg = apply_overrides(cfg, record=f"{folder}/logs/", controller="explore", duration=12.0)
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, rate_hz=10.0))
    result = run_config(cfg, log=lambda *a: None)
    assert result.trials == 4
    return folder, sorted((folder / "logs").glob("*.mcap"))


def test_explore_holds_random_actions_for_random_durations_with_the_keeper_at_full_speed(
        explore_logs):
    from logs import read_messages

    _, (log,) = explore_logs
    actions = [m.value for m in read_messages(log, "/policy/action")]
    starts = [m.value for m in read_messages(log, "/trial/event") if m.value["event"] == "start"]
    assert {s["keeper_speed"] for s in starts} == {1.0}
    assert {a["module"] for a in actions} == {"explore"}
    seq = [a["action"] for a in actions if a["trial"] == 0]
    assert len(set(seq)) >= 4
    holds = np.diff(np.flatnonzero(np.diff(seq) != 0))
    assert 1.5 < holds.mean() < 15  # geometric holds, mean 5 decisions (a redraw may repeat)


def test_exploration_log_to_identify_to_short_train_to_the_learned_policy_in_the_loop(
        explore_logs, capsys):
    from logs import read_messages
    from robot.assemble import run_config
    from robot.config import apply_overrides, load_config
    from tests.robot.test_full_loop import easy

    folder, logs = explore_logs
    model, run = folder / "model", folder / "run"
    assert main(["identify", *map(str, logs), "--out", str(model), "--lag", "3",
                 "--min-segment", "10"]) == 0
    assert (model / "quantiser.npz").is_file() and (model / "local_model.json").is_file()
    report = json.loads((model / "report.json").read_text())
    assert report["trials"] == 4 and report["samples"] > 300
    assert main(["train", "--model", str(model), "--trials", "300", "--batch", "64",
                 "--out", str(run)]) == 0
    policy = run / "policy.npz"
    assert policy.is_file()
    capsys.readouterr()
    cfg = easy(load_config(CONFIGS / "sim.toml"), trials=1, record=folder / "learned.mcap")
    cfg = apply_overrides(cfg, controller=str(policy), duration=3.0)
    result = run_config(cfg, log=lambda *a: None)
    assert result.trials == 1 and result.summary["decisions"] > 20
    states = [m.value for m in read_messages(folder / "learned.mcap", "/estimator/state")]
    assert len(states) == result.summary["decisions"]
    # The loop's estimators are the identified models: the states have their orders.
    orders = {o: r["order"] for o, r in report["objects"].items()}
    assert {o: len(states[0][o]["x"]) for o in orders} == orders


def test_identify_on_too_little_data_says_how_much_more_it_needs(tmp_path, capsys):
    rng = np.random.default_rng(0)
    f = rng.uniform(0.05, 0.5, size=(40, 20))  # every object in view for 40 steps
    np.savez(tmp_path / "short.npz", features_0=f, actions_0=rng.integers(0, 7, 40))
    assert main(["identify", str(tmp_path / "short.npz"), "--out", str(tmp_path / "m"),
                 "--lag", "3"]) == 2
    err = capsys.readouterr().err
    assert "usable windows" in err and "more samples" in err
    np.savez(tmp_path / "gappy.npz", features_0=np.where(np.arange(40)[:, None] % 8 < 4, f, 0),
             actions_0=rng.integers(0, 7, 40))
    assert main(["identify", str(tmp_path / "gappy.npz"), "--out", str(tmp_path / "m")]) == 2
    assert "the longest is 4" in capsys.readouterr().err


def test_identify_takes_a_decision_taken_while_stopped_as_the_stop_action():
    feats = {"ball": [0.1] * 4, "goal": [0.1] * 11, "robot": [0.1] * 5}
    msgs = []
    for step in range(4):
        msgs += [("/perception/features", {**feats, "frame_seq": step}),
                 ("/policy/action", {"step": step, "trial": 0, "frame_seq": step,
                                     "action": 1, "v": 1, "phi": 0}),
                 ("/safety/state", {"step": step, "moving": step >= 2})]
    ((rows, codes),) = _loop_trials(msgs)
    assert len(rows) == 4 and codes == [(0.0, 0.0), (0.0, 0.0), (1.0, 0.0), (1.0, 0.0)]
