import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the pybullet camera needs the 'sim' extra")

from hal.errors import DeviceNotConnectedError  # noqa: E402
from hal.pybullet_backends import PybulletCamera, PybulletCameraConfig, SimClock  # noqa: E402
from sim.world import PybulletWorld  # noqa: E402
from spec.field import BALL_RADIUS_M, COLOR_BALL, goal_mouth_corners  # noqa: E402


@pytest.fixture
def world():
    w = PybulletWorld()
    yield w
    w.close()


def _mask(img, rgb, tol=40):
    ref = np.array(rgb) * 255
    return np.all(np.abs(img.astype(float) - ref) < tol, axis=-1)


@pytest.mark.parametrize("learner, ball", [((0.0, 0.0, 0.3), (1.2, 0.5)),
                                           ((-1.0, 0.5, -0.2), (0.2, -0.1)),
                                           ((1.0, -1.0, 0.8), (1.6, 0.2))])
def test_ball_renders_where_the_camera_model_projects_it(world, learner, ball):
    world.place(learner=learner, ball=ball, keeper=(2.75, 1.8, np.pi))
    with PybulletCamera(world=world) as cam:
        frame = cam.read()
    assert frame.image.shape == (240, 320, 3)
    v, u = np.nonzero(_mask(frame.image, COLOR_BALL))
    assert len(u) > 50
    centroid = np.array([u.mean() + 0.5, v.mean() + 0.5])
    uv, depth = cam.camera.project(np.array([[ball[0], ball[1], BALL_RADIUS_M]]), *learner)
    assert depth[0] > 0
    assert np.linalg.norm(centroid - uv[0]) < 2.0


def test_goal_mouth_renders_as_the_projected_quad(world):
    learner = (1.0, 0.0, 0.0)
    world.place(learner=learner, ball=(-2.0, 0.0), keeper=(-2.5, 1.5, 0.0))
    cam = PybulletCamera(world=world)
    cam.configure()
    img = cam.read().image
    cam.close()
    v, u = np.nonzero(_mask(img, (0.95, 0.85, 0.05), tol=60))
    uv, _ = cam.camera.project(np.array(goal_mouth_corners()), *learner)
    box = np.array([u.min(), u.max() + 1, v.min(), v.max() + 1])
    want = np.array([uv[:, 0].min(), uv[:, 0].max(), uv[:, 1].min(), uv[:, 1].max()])
    assert np.all(np.abs(box - want) < 2.0)


def test_frames_carry_sim_time_and_increasing_sequence(world):
    clock = SimClock(world)
    with PybulletCamera(PybulletCameraConfig(160, 120), world=world) as cam:
        a = cam.read()
        clock.sleep(0.1)
        b = cam.read()
    assert a.image.shape == (120, 160, 3)
    assert (a.seq, b.seq) == (0, 1)
    assert b.stamp_ns - a.stamp_ns >= 100_000_000


def test_read_after_close_is_refused(world):
    cam = PybulletCamera(world=world)
    cam.configure()
    cam.close()
    with pytest.raises(DeviceNotConnectedError):
        cam.read()
