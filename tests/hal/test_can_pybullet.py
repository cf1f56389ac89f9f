"""CanDrive -> simulated CAN nodes -> pybullet joints, in lock-step simulated time."""

from __future__ import annotations

import uuid

import pytest

from tests.hal.can_fixtures import *  # noqa: F403  (pytest fixtures)
from tests.hal.drive_contract import DriveContract, uniform

pytest.importorskip("pybullet", reason="pybullet is the 'sim' extra: pip install 'soccerbot[sim]'")

from hal.can_drive import CanDriveConfig  # noqa: E402
from hal.can_pybullet import make_can_sim  # noqa: E402
from sim.world import PybulletWorld, WorldConfig  # noqa: E402


@pytest.fixture
def world():
    w = PybulletWorld(WorldConfig())
    yield w
    w.close()


@pytest.fixture
def sim_drive(world):
    drive, clock = make_can_sim(world, CanDriveConfig(channel=f"pb-{uuid.uuid4().hex}"))
    drive.configure()
    yield drive, clock
    drive.close()
    clock.close()


def loop(drive, clock, seconds, cmd=None):
    t = clock.time_ns()
    end = t + round(seconds * 1e9)
    while t < end:
        if drive.is_active:
            drive.write(cmd or drive.last_applied)
        drive.read()
        t += 10_000_000
        clock.sleep_until(t)


def test_can_commands_move_the_pybullet_learner(sim_drive, world):
    drive, clock = sim_drive
    x0 = world.poses()["learner"][0]
    drive.activate()
    loop(drive, clock, 1.0, uniform(0.3, 0.0))
    state = drive.read()
    assert not state.has_fault, state.all_faults()
    for m in state.modules:
        assert m.speed_mps == pytest.approx(0.3, abs=0.03)
    assert world.poses()["learner"][0] - x0 > 0.2
    measured, _ = world.module_states("learner")
    assert measured == pytest.approx([0.3] * 4, abs=0.03)
    assert drive.stats["rx_frames"] > 800


def test_steering_goes_through_can_to_the_joints(sim_drive, world):
    drive, clock = sim_drive
    drive.activate()
    loop(drive, clock, 0.6, uniform(0.1, 0.3))
    _, steer = world.module_states("learner")
    assert steer == pytest.approx([0.3] * 4, abs=0.03)
    assert [m.steer_rad for m in drive.read().modules] == pytest.approx([0.3] * 4, abs=0.03)


class TestCanPybulletDriveContract(DriveContract):
    settle_s = 0.5

    @pytest.fixture
    def drive(self, sim_drive):
        self._clock = sim_drive[1]
        return sim_drive[0]

    def settle(self, drive, seconds):
        loop(drive, self._clock, seconds)
