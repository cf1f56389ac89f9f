"""A ``soccerbot run --record`` log of ``configs/sim-can.toml`` with a learned policy: every
channel the run produces has messages, and a replay of it reproduces every decision."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import pytest

pytest.importorskip("pybullet", reason="the simulator (sim extra) is not installed")

from logs import channels as ch  # noqa: E402
from logs import read_messages  # noqa: E402
from robot.assemble import run_config  # noqa: E402
from robot.config import load_config  # noqa: E402
from tests.robot.test_full_loop import easy  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
_channels = itertools.count()


def tiny_policy(folder: Path) -> Path:
    """A policy trained for a few hundred trials on a small model (seconds): it is a real
    learned policy, estimator and quantiser included, not a good one."""
    from learning.train import TrainConfig, build_model, train

    world = {"pocket": True, "keeper": "guard"}  # the shipped sim configs' world
    models, quantiser = build_model(seed=0, n_trials=60, steps=120, **world)
    result = train(models, quantiser,
                   TrainConfig(mode="fixed", trials=300, batch=64, seed=0, **world),
                   eval_trials=0)
    result.save(folder)
    return folder / "policy.npz"


def sim_can(record: Path, controller: str, trials: int = 2, duration: float = 3.0):
    """``configs/sim-can.toml`` at 160x120 from the easy starts, on a channel of its own."""
    cfg = easy(load_config(CONFIGS / "sim-can.toml"), trials=trials, record=record)
    cfg = dataclasses.replace(
        cfg, run=dataclasses.replace(cfg.run, duration_s=duration),
        controller=dataclasses.replace(cfg.controller, kind="learned", policy=str(controller)),
        drive=dataclasses.replace(cfg.drive, config=dataclasses.replace(
            cfg.drive.config, channel=f"run-log-{next(_channels)}")))
    return run_config(cfg, log=lambda *a: None)


@pytest.fixture(scope="module")
def can_log(tmp_path_factory):
    """A 2-trial sim-can run of a learned policy, recorded."""
    folder = tmp_path_factory.mktemp("run-log")
    policy = tiny_policy(folder / "policy")
    path = folder / "run.mcap"
    result = sim_can(path, policy)
    assert result.trials == 2
    return path


def test_sim_can_run_of_a_learned_policy_records_every_channel(can_log):
    counts: dict[str, int] = {}
    for msg in read_messages(can_log, raw=True):
        counts[msg.topic] = counts.get(msg.topic, 0) + 1
    missing = [t for t in ch.LOOP_TOPICS if not counts.get(t)]
    assert not missing, f"no messages on {missing}: {counts}"
    # One features message per frame, one state and codes message per decision.
    assert counts["/perception/features"] >= counts["/camera/image"] * 2
    assert counts["/estimator/state"] == counts["/state/discrete"] == counts["/policy/action"]
    assert counts["/perception/overlay"] == counts["/camera/image"]


def test_recorded_decisions_hold_states_codes_module_and_q_values(can_log):
    actions = [m.value for m in read_messages(can_log, "/policy/action")]
    states = [m.value for m in read_messages(can_log, "/estimator/state")]
    assert [a["step"] for a in actions] == [s["step"] for s in states]
    assert {a["trial"] for a in actions} == {0, 1}
    assert all(len(a["q_values"]) == 7 and a["module"] in ("shoot+avoid", "combined", "hold")
               for a in actions)
    for s in states:
        for obj in ("ball", "goal", "keeper"):
            assert s[obj]["lost"] in (0, 1, 2) and s[obj]["age_steps"] >= 0
            assert (s[obj]["lost"] == 0) == (s[obj]["age_steps"] == 0)
    truth = next(read_messages(can_log, "/sim/ground_truth")).value
    assert len(truth["learner"]) == 3 and len(truth["ball"]) == 2
    frames = [m.value for m in read_messages(can_log, "/can/frames")]
    assert {f["is_rx"] for f in frames} == {True, False}  # set-points out, feedback in


def test_replay_json_of_the_sim_can_log_matches_every_frame_and_every_action(can_log, tmp_path):
    from robot.cli import main

    out = tmp_path / "replay.json"
    assert main(["replay", str(can_log), "--json", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["frames"] > 0 and figures["matched"] == figures["frames"]
    assert figures["input"] == "recorded features"  # JPEG, one frame in three
    assert figures["decisions"] > 20 and figures["trials"] == 2
    assert figures["actions"]["agreement"] == 1.0
    assert figures["states"]["agreement"] == 1.0
    assert all(d["max_abs"] == 0.0 for d in figures["states"]["distance"].values())
    assert set(figures["features"]) >= {"ball", "goal", "robot"}


def test_overlay_decodes_against_its_schema_and_marks_what_perception_found(can_log):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    features = {m.stamp_ns: m.value for m in read_messages(can_log, "/perception/features")}
    images = {m.stamp_ns for m in read_messages(can_log, "/camera/image", raw=True)}
    with open(can_log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        overlays = [(msg, dec) for _, _, msg, dec in
                    reader.iter_decoded_messages(topics=["/perception/overlay"])]
    assert overlays and {msg.log_time for msg, _ in overlays} == images  # one per frame
    drawn = {"ball": 0, "goal": 0}
    for msg, ann in overlays:
        # Decoded by the schema stored in the file, not by our own classes.
        assert ann.DESCRIPTOR.full_name == "foxglove.ImageAnnotations"
        assert ann.timestamp.ToNanoseconds() == msg.log_time
        feats = features[msg.log_time]
        w, h = 160, 120
        if feats["ball_visible"]:
            (circle,) = ann.circles
            assert circle.position.x == pytest.approx((feats["ball"][1] + 1) * w / 2)
            assert circle.position.y == pytest.approx((feats["ball"][2] + 1) * h / 2)
            assert circle.diameter == pytest.approx(2 * feats["ball"][3] * w)
            drawn["ball"] += 1
        else:
            assert not ann.circles
        polygons = [p for p in ann.points if len(p.points) == 4]
        assert len(polygons) == feats["goal_visible"] + feats["robot_visible"]
        drawn["goal"] += feats["goal_visible"]
    assert drawn["ball"] > 0 and drawn["goal"] > 0
