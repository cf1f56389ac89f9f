"""``soccerbot replay``: perception re-run on lossless frames, frames matched to their step,
and the bad inputs (another format version, no frames, a log cut short)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hal.fake import FakeCamera, FakeDrive
from logs.recorder import Recorder, RecorderConfig
from robot import safety as S
from robot.cli import main
from robot.config import ControllerConfig
from robot.loop import ControlLoop, LoopConfig
from robot.replay import replay_log
from robot.rule_controllers import ConstantController
from robot.timing import ManualClock

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
CONTROLLER_META = {"controller": dataclasses.asdict(ControllerConfig())}


@pytest.fixture(scope="module")
def png_log(tmp_path_factory):
    """configs/sim.toml (pybullet, scripted) with every frame recorded as PNG, in chunks
    closed by size only (the wall-time limit would make where they end, and so what a cut
    file keeps, depend on the machine's speed)."""
    pytest.importorskip("pybullet", reason="the simulator (sim extra) is not installed")
    from robot.assemble import run_config
    from robot.config import load_config
    from tests.robot.test_full_loop import easy

    path = tmp_path_factory.mktemp("png-log") / "png.mcap"
    cfg = easy(load_config(CONFIGS / "sim.toml"), trials=1, record=path)
    cfg = dataclasses.replace(
        cfg, run=dataclasses.replace(cfg.run, duration_s=2.0),
        loop=dataclasses.replace(cfg.loop, record_images_every=1),
        recorder=dataclasses.replace(cfg.recorder, image_format="png", chunk_bytes=16 * 1024,
                                     chunk_duration_s=3600.0))
    run_config(cfg, log=lambda *a: None)
    return path


def test_replay_of_lossless_frames_reruns_perception_exactly_and_feeds_it_on(png_log):
    report = replay_log(png_log)
    assert report.frames > 30 and report.matched == report.frames
    assert report.input == "replayed perception"
    assert all(report.features[o]["max_abs"] == 0.0 for o in ("ball", "goal", "robot"))
    assert report.decisions > 10 and report.actions["agreement"] == 1.0
    assert report.states["agreement"] is None  # the scripted controller has no estimator


def test_replay_of_a_log_cut_short_stops_at_its_last_complete_chunk(png_log, tmp_path, capsys):
    full = replay_log(png_log)
    cut = tmp_path / "cut.mcap"
    data = png_log.read_bytes()
    cut.write_bytes(data[: len(data) * 3 // 5])
    assert main(["replay", str(cut), "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "stopped early" in out and "last complete chunk" in out
    figures = json.loads((tmp_path / "r.json").read_text())
    assert 0 < figures["frames"] < full.frames
    assert figures["matched"] >= figures["frames"] - 1  # a frame's features may be cut off
    assert figures["actions"]["agreement"] == 1.0 and "cut short" in figures["stopped"]


def _fake_log(path: Path, metadata: dict, images_every: int = 1, fail_on=()) -> None:
    """A loop on fake devices in simulated time, recorded; perception fails on frame seqs
    ``fail_on``."""
    from perception import extract_features

    clock = ManualClock()
    camera = FakeCamera(clock=clock.now_ns)
    drive = FakeDrive()
    calls = []

    def perceive(image):  # called once per new frame: call k is frame seq k
        calls.append(1)
        if len(calls) - 1 in fail_on:
            raise RuntimeError("perception bug")
        return extract_features(image)

    with Recorder(path, RecorderConfig(image_format="png"), metadata=metadata) as rec:
        camera.configure()
        drive.configure()
        loop = ControlLoop(drive, camera, ConstantController(1), clock,
                           LoopConfig(record_images_every=images_every),
                           S.SafetyMonitor(S.SafetyConfig(auto_arm=True)), perceive=perceive,
                           recorder=rec)
        loop.run(max_cycles=12)
        loop.shutdown()


def test_replay_reports_frames_that_have_no_features_record(tmp_path):
    path = tmp_path / "gaps.mcap"
    meta = {"controller": {"kind": "scripted", "policy": ""}}
    _fake_log(path, meta, fail_on=(3, 7))
    report = replay_log(path)
    assert report.frames == 12 and report.matched == 10
    assert sorted(report.unmatched_seqs) == [3, 7]
    assert "2 frames have no features record" in report.format()


def test_replay_refuses_a_log_of_another_format_version_in_one_line(tmp_path, capsys):
    path = tmp_path / "old.mcap"
    _fake_log(path, {**CONTROLLER_META, "log_format_version": "1"})
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "log format soccerbot.log 1" in err and "replays format" in err


def test_replay_refuses_a_log_without_frames_in_one_line(tmp_path, capsys):
    path = tmp_path / "noframes.mcap"
    _fake_log(path, CONTROLLER_META, images_every=0)
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no camera frames" in err and "record_images_every" in err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a log at all")
    assert main(["replay", str(junk)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err


def test_replayed_decisions_feed_the_estimator_the_recorded_previous_action(tmp_path):
    """A learned controller given the recorded previous action ignores its own."""
    from learning.controller import LearnedController
    from tests.robot.test_run_log import tiny_policy

    policy = tiny_policy(tmp_path / "p")
    own_way, replayed = LearnedController.load(policy), LearnedController.load(policy)
    f = np.zeros(20)
    f[0:4] = (0.01, 0.2, 0.3, 0.05)
    own = own_way.act(f, 0)
    replayed.act(f, 0)
    other = (own + 1) % 7
    own_way.act(f, 1)
    replayed.act(f, 1, previous_action=other)
    assert own_way.explain()["previous_action"] == own
    assert replayed.explain()["previous_action"] == other
    assert not np.array_equal(own_way.explain()["states"]["ball"]["x"],
                              replayed.explain()["states"]["ball"]["x"])
