"""Perception against the analytic projection: synthetic drawings, pybullet renders, camera
conditions, resolutions, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception import Features, default_calibration, extract_features
from sim import projection as proj
from sim.camera import DEFAULT_CAMERA
from sim.testing import scenes as S
from spec.features import FEATURE_DIM, FEATURE_SIZES, FEATURE_SLICES, FIELDS, OBJECTS
from spec.field import BALL_RADIUS_M

CAM = DEFAULT_CAMERA


def test_layout_tiles_the_feature_vector_and_the_camera_matches_the_projection():
    ends = [(FEATURE_SLICES[o].start, FEATURE_SLICES[o].stop) for o in OBJECTS]
    assert ends == [(0, 4), (4, 15), (15, FEATURE_DIM)] and FEATURE_DIM == 20
    assert [len(FIELDS[o]) for o in OBJECTS] == [FEATURE_SIZES[o] for o in OBJECTS]
    cal = default_calibration()
    assert cal.hfov_rad == pytest.approx(CAM.hfov_rad)
    assert cal.camera_height_m == pytest.approx(CAM.mount_z_m)
    assert math.radians(cal.camera_pitch_deg) == pytest.approx(CAM.pitch_rad)
    assert cal.ball_radius_m == pytest.approx(BALL_RADIUS_M)


def _extract_all(images, **kw):
    return [extract_features(im, **kw) for im in images]


def test_features_match_projection_on_synthetic_scenes():
    sc = S.sample_scenes(np.random.default_rng(11), 60)
    imgs = [S.synthetic_image(CAM, sc, i) for i in range(60)]
    r = S.score(CAM, sc, _extract_all(imgs), S.occlusion(CAM, sc))
    assert r["visibility_agree"] >= 0.95, r
    assert r["centroid_px_median"] <= 1.0 and r["centroid_px_p95"] <= 3.0, r
    for obj in ("ball", "goal", "robot"):
        if r[f"{obj}_n_full"]:
            assert r[f"{obj}_area_relerr_median"] <= 0.15, r
    if r["goal_n_full"]:
        assert r["goal_corner_px_p95"] <= 3.0, r


@pytest.fixture(scope="module")
def rendered():
    """60 random scenes rendered by the pybullet world (the world is closed afterwards)."""
    pytest.importorskip("pybullet", reason="rendered scenes need the 'sim' extra (pybullet)")
    from sim.world import PybulletWorld

    sc = S.sample_scenes(np.random.default_rng(7), 60)
    with PybulletWorld() as world:
        imgs = S.render_images(world, CAM, sc)
    return sc, imgs, S.occlusion(CAM, sc)


def test_features_match_projection_on_rendered_scenes(rendered):
    sc, imgs, occ = rendered
    r = S.score(CAM, sc, _extract_all(imgs), occ)
    assert r["visibility_agree"] >= 0.95, r
    assert r["centroid_px_median"] <= 1.5 and r["centroid_px_p95"] <= 4.0, r
    for obj in ("ball", "goal", "robot"):
        assert r[f"{obj}_n_full"] > 0, r
        assert r[f"{obj}_area_relerr_median"] <= 0.15, r
    assert r["goal_corner_px_median"] <= 3.0, r


@pytest.mark.parametrize("condition", [c for c in S.CONDITIONS if c != "clean"])
def test_features_robust_to_camera_condition(rendered, condition):
    sc, imgs, occ = rendered
    rng = np.random.default_rng(3)
    r = S.score(CAM, sc, _extract_all([S.degrade(im, condition, rng) for im in imgs]), occ)
    assert r["visibility_agree"] >= 0.93, r
    assert r["centroid_px_median"] <= 2.0 and r["centroid_px_p95"] <= 5.0, r
    for obj in ("ball", "goal", "robot"):
        assert r[f"{obj}_area_relerr_median"] <= 0.2, r


def test_features_are_resolution_independent_on_synthetic_scenes():
    sc = S.sample_scenes(np.random.default_rng(2), 20)
    small, large = CAM.with_resolution(160, 120), CAM.with_resolution(640, 480)
    hidden = S.occlusion(CAM, sc) > 0.02  # recovering hidden parts depends on resolution
    for i in range(20):
        a = extract_features(S.synthetic_image(small, sc, i))
        b = extract_features(S.synthetic_image(large, sc, i))
        for k, name in enumerate(("ball", "goal", "robot")):
            va, vb = getattr(a, name), getattr(b, name)
            if getattr(a, f"{name}_visible") and getattr(b, f"{name}_visible") and \
                    vb[0] > 0.004 and not hidden[i, k]:  # >= 77 px at 160x120
                # positions within 2 px of the small image; areas within 25 %
                np.testing.assert_allclose(va[1:3], vb[1:3], atol=2 / 60)
                assert va[0] == pytest.approx(vb[0], rel=0.25)


def test_ball_cut_by_the_border_gives_its_true_centre_and_size():
    yaw = -(CAM.hfov_rad / 2 - 0.10)  # the ball's centre just inside the left border
    sc = {k: np.array([v]) for k, v in zip(S.KEYS, (0.0, 0.0, yaw, 1.0, 0.0, 2.75, 0.0,
                                                      math.pi))}
    truth, _, _ = proj.project_features(CAM, *S.scene_args(sc))
    assert truth[0, 1] - 2 * truth[0, 3] < -1.0  # really cut by the left border
    f = extract_features(S.synthetic_image(CAM, sc, 0))
    assert f.ball_visible
    np.testing.assert_allclose(f.ball[1:3] * [160, 120], truth[0, 1:3] * [160, 120], atol=1.0)
    assert f.ball[0] == pytest.approx(truth[0, 0], rel=0.08)


def test_goal_corner_hidden_by_the_keeper_is_recovered():
    # The keeper stands in front of the goal's left post and hides its bottom-left corner.
    sc = {k: np.array([v]) for k, v in zip(S.KEYS, (1.2, 0.0, 0.0, 1.0, -1.5, 2.7, 0.72,
                                                      math.pi))}
    _, goal, _ = proj.project_features(CAM, *S.scene_args(sc))
    occ = S.occlusion(CAM, sc)
    assert occ[0, 1] > 0.02  # the goal is partly hidden
    f = extract_features(S.synthetic_image(CAM, sc, 0))
    err = np.hypot(*((f.goal[3:] - goal[0, 3:]).reshape(4, 2) * [160, 120]).T)
    assert err.max() <= 3.0, err


def test_vector_has_the_documented_order():
    f = Features(np.arange(4.0), np.arange(4.0, 15.0), np.arange(15.0, 20.0), True, True, True)
    np.testing.assert_array_equal(f.vector(), np.arange(20.0))


@pytest.mark.parametrize("bad, what", [
    (np.zeros((240, 320, 3), np.float32), "dtype"),
    (np.zeros((240, 320), np.uint8), "shape"),
    (np.zeros((240, 320, 4), np.uint8), "shape"),
    (np.zeros((0, 0, 3), np.uint8), "8x8"),
    (np.zeros((240, 0, 3), np.uint8), "8x8"),
    ([[0, 0, 0]], "numpy"),
])
def test_bad_input_raises_clear_value_error(bad, what):
    with pytest.raises(ValueError, match=what):
        extract_features(bad)


@pytest.mark.parametrize("kind", ["black", "white", "noise", "grey-noise"])
def test_blank_or_noise_frames_give_not_visible_features(kind):
    rng = np.random.default_rng(0)
    img = {"black": np.zeros((240, 320, 3), np.uint8),
           "white": np.full((240, 320, 3), 255, np.uint8),
           "noise": rng.integers(0, 256, (240, 320, 3), dtype=np.uint8),
           "grey-noise": np.repeat(rng.integers(0, 256, (240, 320, 1), dtype=np.uint8), 3, 2),
           }[kind]
    f = extract_features(img)
    assert not (f.ball_visible or f.goal_visible or f.robot_visible)
    assert np.isfinite(f.vector()).all() and not f.vector().any()


def test_non_contiguous_image_is_accepted():
    sc = S.sample_scenes(np.random.default_rng(4), 1)
    img = S.synthetic_image(CAM, sc, 0)
    flipped = img[:, ::-1][:, ::-1]  # a strided view with the same content
    np.testing.assert_allclose(extract_features(flipped).vector(), extract_features(img).vector())


def test_random_blobs_never_raise_or_give_nan():
    rng = np.random.default_rng(9)
    colours = [(255, 102, 0), (242, 217, 13), (217, 26, 191), (26, 115, 31), (40, 60, 230)]
    for _ in range(60):
        img = np.zeros((48, 64, 3), np.uint8)
        img[:] = colours[3]
        for _ in range(rng.integers(1, 12)):
            y, x = rng.integers(0, 48), rng.integers(0, 64)
            hh, ww = rng.integers(1, 6, 2)
            img[y:y + hh, x:x + ww] = colours[rng.integers(0, 5)]
        f = extract_features(img)
        v = f.vector()
        assert np.isfinite(v).all()
        assert f.ball_visible == bool(v[0] > 0) and f.goal_visible == bool(v[4] > 0)
        assert f.robot_visible == bool(v[15] > 0)


def test_goal_bottom_hidden_by_the_ball_and_the_keeper_is_recovered():
    # Ball (left) and keeper (right) hide the goal's whole bottom edge, so the posts do not
    # meet below them: the bottom corners come from the top corners and the mouth's height.
    sc = {k: np.array([v]) for k, v in zip(S.KEYS, (2.6, 1.2, -1.02, 2.9, 0.83, 2.75, 0.56,
                                                      math.pi))}
    _, goal, _ = proj.project_features(CAM, *S.scene_args(sc))
    assert S.occlusion(CAM, sc)[0, 1] > 0.3  # much of the goal is hidden
    f = extract_features(S.synthetic_image(CAM, sc, 0))
    err = np.hypot(*((f.goal[3:] - goal[0, 3:]).reshape(4, 2) * [160, 120]).T)
    assert err.max() <= 3.0, err  # (62.9 px at the bottom-left without the recovery)
    assert f.goal[0] == pytest.approx(goal[0, 0], rel=0.1)


def test_calibration_carries_the_mouth_height():
    from spec.field import GOAL_HEIGHT_M

    cal = default_calibration()
    assert cal.goal_height_m == pytest.approx(GOAL_HEIGHT_M)
    with pytest.raises(ValueError, match="goal_height_m must be > 0"):
        type(cal)(ball=cal.ball, goal=cal.goal, robot=cal.robot, goal_height_m=0.0)


def test_rendered_ball_at_the_bumper_has_its_true_size():
    """The pybullet ball is drawn as a fine sphere: TinyRenderer's GEOM_SPHERE polyhedron lay
    inside the silhouette, and a ball at the bumper came out 15 % too small (area 0.273
    against 0.320)."""
    pytest.importorskip("pybullet", reason="rendering needs the 'sim' extra (pybullet)")
    from sim.world import PybulletWorld, WorldConfig
    from spec.field import ROBOT_LENGTH_M

    with PybulletWorld(WorldConfig(learner_pocket=True)) as world:
        world.reset()
        world.place(learner=(0.0, 0.0, 0.0), ball=(ROBOT_LENGTH_M / 2 + BALL_RADIUS_M, 0.0),
                    keeper=(-3.0, 1.5, 0.0))
        f = extract_features(world.render(CAM))
        truth = proj.project_features(CAM, 0.0, 0.0, 0.0, ROBOT_LENGTH_M / 2 + BALL_RADIUS_M,
                                      0.0, -3.0, 1.5, 0.0)[0]
    assert f.ball_visible
    assert f.ball[0] == pytest.approx(truth[0, 0], rel=0.02)
    np.testing.assert_allclose(f.ball[1:], truth[0, 1:], atol=0.01)
