"""The loop over the CAN drive with simulated nodes moving the pybullet robot: a lost node
stops the motors within one cycle of the drive reporting it, and the full loop from
``configs/sim-can.toml`` scores and records."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the simulator (sim extra) is not installed")

from hal.can_drive import CanDriveConfig  # noqa: E402
from hal.can_pybullet import make_can_sim  # noqa: E402
from hal.fake import FakeCamera  # noqa: E402
from robot import safety as S  # noqa: E402
from robot.assemble import run_config  # noqa: E402
from robot.config import load_config  # noqa: E402
from robot.loop import ControlLoop, LoopConfig  # noqa: E402
from robot.rule_controllers import FORWARD, ConstantController  # noqa: E402
from sim.world import PybulletWorld, WorldConfig  # noqa: E402
from tests.robot.test_full_loop import SIM_TOPICS, check_log, easy  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
_channels = itertools.count()


def test_lost_can_node_stops_all_motors_within_one_cycle():
    world = PybulletWorld(WorldConfig())
    world.reset()
    cfg = CanDriveConfig(channel=f"loop-test-{next(_channels)}", max_speed_mps=0.81)
    drive, clock = make_can_sim(world, cfg)
    camera = FakeCamera(clock=clock.time_ns)
    features = np.zeros(20)
    features[0:4] = (0.05, 0.0, 0.2, 0.1)
    period = LoopConfig().period_ns
    try:
        drive.configure()
        camera.configure()
        loop = ControlLoop(drive, camera, ConstantController(FORWARD), clock, LoopConfig(),
                           S.SafetyMonitor(S.SafetyConfig(auto_arm=True)),
                           perceive=lambda image: features)

        def step():
            t = clock.time_ns() + period
            clock.sleep_until(t)
            loop.cycle(t)

        for _ in range(20):
            step()
        assert loop.last_reasons == () and np.all(drive.last_applied.speeds() > 0.3)
        silenced_ns = clock.time_ns()
        clock.nodes.silence(cfg.drive_node_ids[0])
        while S.DRIVE_FAULT not in loop.last_reasons:
            assert clock.time_ns() - silenced_ns < 400_000_000, "fault not seen in 400 ms"
            assert np.all(drive.last_applied.speeds() > 0.3)
            step()
        # The cycle that read the fault commanded zero speed on every module.
        assert np.all(drive.last_applied.speeds() == 0.0)
        assert any("lost" in f for f in drive.read().all_faults())
        for _ in range(15):
            step()
        speed, _ = world.module_states("learner")
        assert np.all(np.abs(speed[1:]) < 0.05), speed  # the healthy axes really stopped
    finally:
        drive.close()
        clock.close()
        camera.close()
        world.close()


def test_sim_can_config_full_loop_scores_and_records(tmp_path):
    cfg = easy(load_config(CONFIGS / "sim-can.toml"), trials=3, record=tmp_path / "can.mcap")
    cfg = dataclasses.replace(cfg, drive=dataclasses.replace(cfg.drive, config=dataclasses.replace(
        cfg.drive.config, channel=f"loop-test-{next(_channels)}")))
    result = run_config(cfg, log=lambda *a: None)
    assert result.trials == 3
    assert result.goals >= 1, result.outcomes
    check_log(tmp_path / "can.mcap", 3, SIM_TOPICS + ("/can/frames",))
