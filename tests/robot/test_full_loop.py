"""The full loop in simulated time: pybullet drive + rendered camera + perception + scripted
controller + recording, from ``configs/sim.toml``; it scores and leaves a readable MCAP log."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

pytest.importorskip("pybullet", reason="the simulator (sim extra) is not installed")

from logs import read_messages  # noqa: E402
from robot.assemble import run_config
from robot.config import (
    apply_overrides,  # noqa: E402
    load_config,  # noqa: E402
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def easy(cfg, trials: int, record: Path):
    """Easy starts (ball near the goal, learner behind it: Learning from Easy Missions)."""
    cfg = apply_overrides(cfg, record=str(record), trials=trials, duration=15.0)
    # 160x120 renders 4x faster than the file's 320x240; perception is resolution-independent.
    camera = dataclasses.replace(cfg.camera, config=dataclasses.replace(
        cfg.camera.config, width=160, height=120))
    return dataclasses.replace(cfg, camera=camera,
                               sim=dataclasses.replace(cfg.sim, difficulty=0.0, seed=3))


#: what every simulator run records, whatever its drive and controller
SIM_TOPICS = ("/camera/image", "/perception/overlay", "/perception/features", "/policy/action",
              "/drive/command", "/drive/state", "/safety/state", "/sim/ground_truth",
              "/loop/timing", "/trial/event")


def check_log(path: Path, trials: int, topics_wanted=SIM_TOPICS) -> dict[str, int]:
    """Every wanted topic has messages, and the trials' events are there; topic -> count."""
    topics: dict[str, int] = {}
    events = []
    for msg in read_messages(path):
        topics[msg.topic] = topics.get(msg.topic, 0) + 1
        if msg.topic == "/trial/event":
            events.append(msg.value["event"])
    for topic in topics_wanted:
        assert topics.get(topic, 0) > 0, f"no {topic} in the log: {topics}"
    assert events.count("start") == trials and events.count("end") == trials
    assert "goal" in events
    return topics


def test_sim_config_full_loop_scores_and_records(tmp_path):
    cfg = easy(load_config(CONFIGS / "sim.toml"), trials=2, record=tmp_path / "run.mcap")
    result = run_config(cfg, log=lambda *a: None)
    assert result.trials == 2
    assert result.goals >= 1, result.outcomes
    s = result.summary
    assert s["cycles"] > 0 and s["decisions"] > 0 and s["overruns"] == 0
    assert s["queue_drops"].get("recorder", 0) == 0
    check_log(tmp_path / "run.mcap", 2)
