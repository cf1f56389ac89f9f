import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the pybullet drive needs the 'sim' extra")

from hal.pybullet_backends import PybulletDrive, PybulletDriveConfig, SimClock  # noqa: E402
from hal.registry import load_backend  # noqa: E402
from hal.types import DriveCommand  # noqa: E402
from sim.world import PybulletWorld  # noqa: E402
from spec.kinematics import action_to_modules, action_to_twist, integrate_pose  # noqa: E402
from tests.hal.drive_contract import DriveContract  # noqa: E402


@pytest.fixture
def world():
    w = PybulletWorld()
    w.place(learner=(-1.5, 0.0, 0.0), ball=(-2.5, 1.5), keeper=(2.75, 1.5, np.pi))
    yield w
    w.close()
    assert w.closed


class TestPybulletDrive(DriveContract):
    tracking_tolerance = 0.02

    @pytest.fixture
    def drive(self, world):
        d = PybulletDrive(world=world)
        d.configure()
        yield d
        d.close()

    def settle(self, drive, seconds: float) -> None:
        SimClock(drive.world).sleep(seconds)


def test_registry_name_loads_the_pybullet_drive():
    assert load_backend("drive", "pybullet") is PybulletDrive


def test_steer_limit_beyond_the_joints_is_refused():
    with pytest.raises(ValueError, match="exceeds the steering joints"):
        PybulletDriveConfig(max_steer_rad=3.0)


@pytest.mark.parametrize("v, phi", [(1, 0), (1, 1), (-1, -1)])
def test_chassis_follows_the_commanded_4ws_twist(world, v, phi):
    clock = SimClock(world)
    with PybulletDrive(world=world) as drive:
        drive.activate()
        drive.write(DriveCommand.from_arrays(*action_to_modules(v, phi)))
        clock.sleep(0.3)  # steering settles
        start = world.poses()["learner"]
        clock.sleep(1.5)
        end = world.poses()["learner"]
    want = integrate_pose(*start, *action_to_twist(v, phi), 1.5)
    travelled = 1.5 * abs(action_to_twist(v, phi)[0])
    assert np.hypot(end[0] - want[0], end[1] - want[1]) < 0.03 * travelled
    assert abs(np.angle(np.exp(1j * (end[2] - want[2])))) < 0.03


def test_sim_clock_steps_the_world_to_the_deadline(world):
    clock = SimClock(world)
    t0 = clock.time_ns()
    clock.sleep_until(t0 + 100_000_000)
    assert 100_000_000 <= clock.time_ns() - t0 < 100_000_000 + 5_000_000
    assert clock.sleep_until(t0) == [] and clock.time_ns() >= t0 + 100_000_000
