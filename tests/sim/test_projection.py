"""The analytic projection against a brute-force ray caster, and its rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera import DEFAULT_CAMERA, CameraModel
from sim.projection import project_features
from sim.testing.reference_projection import reference_project_features
from spec.features import FEATURE_SIZES, MIN_AREA_FRAC, OBJECTS
from spec.field import (
    BALL_RADIUS_M,
    GOAL_LINE_X_M,
    ROBOT_CLEARANCE_M,
    ROBOT_HEIGHT_M,
    ROBOT_LENGTH_M,
    ROBOT_WIDTH_M,
    goal_mouth_corners,
    robot_box_corners,
)

CAM = DEFAULT_CAMERA


def _rays(camera: CameraModel, lx, ly, lyaw):
    """World origin (3,) and unit directions (H, W, 3) through every pixel centre."""
    origin = np.array([float(v) for v in camera.camera_position(lx, ly, lyaw)])
    basis = camera.world_to_camera(origin + np.eye(3), lx, ly, lyaw)  # rows: R @ e_i
    rot = basis.T  # camera = rot @ (world - origin)
    u = np.arange(camera.width) + 0.5
    v = np.arange(camera.height) + 0.5
    uu, vv = np.meshgrid(u, v)
    dc = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy,
                   np.ones_like(uu)], axis=-1)
    dw = dc @ rot  # rot.T @ d for each pixel
    return origin, dw / np.linalg.norm(dw, axis=-1, keepdims=True)


def _ray_mask_ball(camera, pose, ball):
    o, d = _rays(camera, *pose)
    c = np.array([ball[0], ball[1], BALL_RADIUS_M]) - o
    tc = d @ c
    dist2 = c @ c - tc**2
    return (tc > 0) & (dist2 <= BALL_RADIUS_M**2)


def _ray_mask_goal(camera, pose):
    o, d = _rays(camera, *pose)
    x0 = goal_mouth_corners()[0][0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (x0 - o[0]) / d[..., 0]
    p = o + t[..., None] * d
    (_, yl, zt), (_, yr, _), _, _ = goal_mouth_corners()
    return (t > 0) & (p[..., 1] <= yl) & (p[..., 1] >= yr) & (p[..., 2] >= 0) & (p[..., 2] <= zt)


def _ray_mask_box(camera, pose, keeper):
    o, d = _rays(camera, *pose)
    kx, ky, kyaw = keeper
    c, s = math.cos(kyaw), math.sin(kyaw)
    rel = o - np.array([kx, ky, 0.0])
    ol = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]])
    dl = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)
    lo = np.array([-ROBOT_LENGTH_M / 2, -ROBOT_WIDTH_M / 2, ROBOT_CLEARANCE_M])
    hi = np.array([ROBOT_LENGTH_M / 2, ROBOT_WIDTH_M / 2, ROBOT_CLEARANCE_M + ROBOT_HEIGHT_M])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - ol) / dl, (hi - ol) / dl
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    return (tmax >= np.maximum(tmin, 0.0))


def _mask_stats(mask, camera):
    w, h = camera.width, camera.height
    vv, uu = np.nonzero(mask)
    area = mask.sum()
    cu, cv = uu.mean() + 0.5, vv.mean() + 0.5
    return area / (w * h), (cu - w / 2) / (w / 2), (cv - h / 2) / (h / 2), uu, vv


SCENES = [
    # learner (x, y, yaw), ball (x, y), keeper (x, y, yaw)
    ((0.0, 0.0, 0.0), (1.0, 0.0), (2.75, 0.0, math.pi)),
    ((1.0, 0.5, -0.2), (1.8, 0.1), (2.6, 0.3, math.pi)),
    ((0.5, -1.0, 0.5), (1.2, -0.5), (2.7, -0.4, 2.5)),
    ((-1.0, 1.2, -0.3), (0.2, 0.9), (1.0, 0.4, 1.0)),
]


@pytest.mark.parametrize("scene", SCENES)
def test_features_match_ray_casting_when_fully_visible(scene):
    cam = CAM.with_resolution(640, 480)
    pose, ball_xy, keeper = scene
    ball, goal, robot = (f[0] for f in project_features(cam, *pose, *ball_xy, *keeper))
    bm = _ray_mask_ball(cam, pose, ball_xy)
    a, x, y, _, _ = _mask_stats(bm, cam)
    assert ball[0] == pytest.approx(a, rel=0.03)
    assert ball[1:3] == pytest.approx([x, y], abs=2 / 320)
    assert ball[3] == pytest.approx(math.sqrt(a * cam.height / cam.width / math.pi), rel=0.02)
    gm = _ray_mask_goal(cam, pose)
    a, x, y, _, _ = _mask_stats(gm, cam)
    assert goal[0] == pytest.approx(a, rel=0.03)
    assert goal[1:3] == pytest.approx([x, y], abs=2 / 320)
    km = _ray_mask_box(cam, pose, keeper)
    a, x, y, uu, vv = _mask_stats(km, cam)
    assert robot[0] == pytest.approx(a, rel=0.05)
    assert robot[1:3] == pytest.approx([x, y], abs=2 / 320)
    assert robot[3] == pytest.approx((uu.max() - uu.min() + 1) / cam.width, abs=3 / 640)
    assert robot[4] == pytest.approx((vv.max() - vv.min() + 1) / cam.height, abs=3 / 480)


def test_goal_corners_are_in_feature_order_when_facing_the_goal():
    _, goal, _ = project_features(CAM, 0.0, 0.3, 0.1, 1.0, 0.0, 2.75, 0.0, math.pi)
    tl, tr, br, bl = goal[0, 3:].reshape(4, 2)
    assert tl[0] < tr[0] and bl[0] < br[0]
    assert tl[1] < bl[1] and tr[1] < br[1]
    # The corners are the mouth corners' own projections when the goal is wholly in view.
    uv, _ = CAM.project(np.array(goal_mouth_corners()), 0.0, 0.3, 0.1)
    xy = (uv - [CAM.width / 2, CAM.height / 2]) / [CAM.width / 2, CAM.height / 2]
    np.testing.assert_allclose(goal[0, 3:].reshape(4, 2), xy, atol=1e-9)


def test_objects_behind_the_camera_are_not_visible_zero_vectors():
    ball, goal, robot, vis = project_features(CAM, 0.0, 0.0, math.pi, 1.0, 0.0, 2.75, 0.0,
                                              math.pi, return_visible=True)
    assert not vis.any()
    assert not ball.any() and not goal.any() and not robot.any()


def test_cut_ball_keeps_its_whole_ellipse_when_centre_in_view():
    # Yaw so that the ball sits at the image's left edge region.
    pose = (0.0, 0.0, -(CAM.hfov_rad / 2 - 0.10))
    ball, _, _, vis = project_features(CAM, *pose, 1.0, 0.0, 2.75, 0.0, math.pi,
                                       return_visible=True)
    assert vis[0, 0]
    left_edge = ball[0, 1] - ball[0, 3] * 2  # centre minus radius, in x units (W/2 per unit)
    assert left_edge < -1.0 < ball[0, 1]  # cut by the border, centre inside
    full, _, _ = project_features(CAM, 0.0, 0.0, 0.0, 1.0, 0.0, 2.75, 0.0, math.pi)
    assert ball[0, 0] > full[0, 0]  # off-axis sphere looks larger, not clipped


def test_ball_hidden_behind_keeper_is_not_visible():
    _, _, robot, vis = project_features(CAM, 0.0, 0.0, 0.0, 1.8, 0.0, 1.4, 0.0, math.pi,
                                        return_visible=True)
    assert vis[0, 2] and not vis[0, 0]
    _, _, _, vis = project_features(CAM, 0.0, 0.0, 0.0, 0.9, 0.0, 1.4, 0.0, math.pi,
                                    return_visible=True)
    assert vis[0, 0]  # in front of the keeper: visible


def test_features_are_resolution_independent():
    rng = np.random.default_rng(3)
    n = 200
    args = (rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-1, 1, n),
            rng.uniform(-2, 2.5, n), rng.uniform(-1.5, 1.5, n), rng.uniform(1, 2.8, n),
            rng.uniform(-1, 1, n), rng.uniform(-3, 3, n))
    small = project_features(CAM.with_resolution(160, 120), *args, return_visible=True)
    large = project_features(CAM.with_resolution(640, 480), *args, return_visible=True)
    same = small[3] == large[3]
    assert same.mean() > 0.97  # only objects at the visibility threshold may differ
    for k, obj in enumerate(("ball", "goal", "robot")):
        rows = same[:, k]
        np.testing.assert_allclose(small[k][rows], large[k][rows], atol=1e-9, err_msg=obj)


def test_batched_equals_one_scene_at_a_time_and_is_finite():
    rng = np.random.default_rng(5)
    n = 300
    args = [rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(-3, 3, n),
            rng.uniform(-2, 2, n), rng.uniform(-np.pi, np.pi, n)]
    batch = project_features(CAM, *args, return_visible=True)
    assert [b.shape for b in batch[:3]] == [(n, FEATURE_SIZES[k]) for k in OBJECTS]
    for arr in batch[:3]:
        assert np.isfinite(arr).all()
    for i in range(0, n, 37):
        one = project_features(CAM, *(a[i] for a in args), return_visible=True)
        for b, o in zip(batch, one):
            np.testing.assert_allclose(b[i], o[0], atol=1e-12)
    # visible <=> area > 0, and visible goal/robot areas are at least the threshold
    for k in range(3):
        assert np.array_equal(batch[3][:, k], batch[k][:, 0] > 0)
    for k in (1, 2):
        assert (batch[k][batch[3][:, k], 0] >= MIN_AREA_FRAC).all()


def test_keeper_straddling_the_near_plane_gives_finite_clipped_features():
    # Keeper right in front of and beside the camera: part of its box is behind the camera.
    _, _, robot, vis = project_features(CAM, 0.0, 0.0, 0.0, 1.0, 1.0, 0.15, 0.25, 0.3,
                                        return_visible=True)
    assert np.isfinite(robot).all()
    if vis[0, 2]:
        assert 0 < robot[0, 0] <= 1.0 and 0 < robot[0, 3] <= 1.0 and 0 < robot[0, 4] <= 1.0


def test_keeper_wholly_behind_a_nearer_ball_is_not_visible():
    # The keeper is cut by the right border and the rest of it is behind the ball.
    scene = (-0.174, -0.369, 1.096, 1.979, 0.743, 2.503, 0.702, 3.065)
    _, _, robot, vis = project_features(CAM, *scene, return_visible=True)
    assert vis[0, 0] and not vis[0, 2] and not robot.any()
    # Without the ball in the way the same keeper is visible.
    moved = (*scene[:3], -2.0, -1.5, *scene[5:])
    _, _, robot, vis = project_features(CAM, *moved, return_visible=True)
    assert vis[0, 2] and robot[0, 0] > 0


def _scene_sets(rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """Random scenes (8 pose arrays each) that exercise every branch of the projection."""
    def u(lo, hi, n):
        return rng.uniform(lo, hi, n)

    sets = {}
    n = 8000  # anywhere, any heading: objects behind the camera, cut, out of view
    sets["uniform"] = [u(-3, 3, n), u(-2, 2, n), u(-np.pi, np.pi, n), u(-3, 3, n), u(-2, 2, n),
                       u(-3, 3, n), u(-2, 2, n), u(-np.pi, np.pi, n)]
    n = 5000  # towards the goal, keeper in front of it (training-like)
    lx, ly = u(-2.5, 1.5, n), u(-1.5, 1.5, n)
    sets["shooting"] = [lx, ly, u(-0.8, 0.8, n), lx + u(0.2, 1.5, n), ly + u(-0.5, 0.5, n),
                        u(2.0, 2.9, n), u(-0.8, 0.8, n), u(-np.pi, np.pi, n)]
    n = 3000  # keeper right in front of or beside the camera: near-plane and border cuts
    lx, ly, yaw = u(-2, 2, n), u(-1.5, 1.5, n), u(-np.pi, np.pi, n)
    r, a = u(0.05, 0.9, n), u(-1.2, 1.2, n)
    sets["keeper_close"] = [lx, ly, yaw, lx + u(-2, 2, n), ly + u(-2, 2, n),
                            lx + r * np.cos(yaw + a), ly + r * np.sin(yaw + a),
                            u(-np.pi, np.pi, n)]
    n = 3000  # ball, keeper on one line of sight (either order): ball hidden / keeper covered
    lx, ly, yaw = u(-2.5, 1.0, n), u(-1.2, 1.2, n), u(-0.6, 0.6, n)
    d1, d2 = u(0.25, 1.2, n), u(0.25, 2.0, n)
    first = rng.random(n) < 0.5
    db, dk = np.where(first, d1, d1 + d2), np.where(first, d1 + d2, d1)
    sets["occlusion"] = [lx, ly, yaw, lx + db * np.cos(yaw), ly + db * np.sin(yaw) + u(-.1, .1, n),
                         lx + dk * np.cos(yaw), ly + dk * np.sin(yaw) + u(-.15, .15, n),
                         u(-np.pi, np.pi, n)]
    n = 1000  # around a keeper cut by the border, the rest behind the ball: keeper covered
    # (a keeper wholly in the image is never covered: a farther box is taller than the ball)
    scene = (-0.174, -0.369, 1.096, 1.979, 0.743, 2.503, 0.702, 3.065)
    sets["covered"] = [v + u(-0.03, 0.03, n) for v in scene]
    n = 2000  # close to the goal: the mouth cut by the borders or partly behind the camera
    sets["goal_close"] = [u(1.6, 2.95, n), u(-1.8, 1.8, n), u(-2.0, 2.0, n), u(-3, 3, n),
                          u(-2, 2, n), u(-3, 3, n), u(-2, 2, n), u(-np.pi, np.pi, n)]
    return sets


def _assert_equal_features(new, ref, label):
    np.testing.assert_array_equal(new[3], ref[3], err_msg=f"{label}: visibility")
    for k, obj in enumerate(("ball", "goal", "robot")):
        assert new[k].shape == ref[k].shape and new[k].dtype == ref[k].dtype
        np.testing.assert_allclose(new[k], ref[k], rtol=1e-9, atol=1e-12,
                                   err_msg=f"{label}: {obj}")


@pytest.fixture(scope="module")
def scene_sets():
    return _scene_sets(np.random.default_rng(20260613))


def test_compiled_features_equal_the_numpy_reference_on_random_scenes(scene_sets):
    total: dict[str, int] = {}
    for label, args in scene_sets.items():
        stats: dict = {}
        ref = reference_project_features(CAM, *args, return_visible=True, stats=stats)
        new = project_features(CAM, *args, return_visible=True)
        _assert_equal_features(new, ref, label)
        for key, v in stats.items():
            total[key] = total.get(key, 0) + v
    assert sum(len(a[0]) for a in scene_sets.values()) >= 20000
    # The edge cases were exercised, not only the easy ones.
    for key in ("ball", "goal", "robot", "ball_hidden", "keeper_covered", "ball_behind_camera",
                "goal_behind_camera", "ball_cut", "goal_cut", "keeper_cut"):
        assert total[key] >= 20, (key, total)


def test_compiled_features_equal_the_reference_when_the_keeper_straddles_the_near_plane(
        scene_sets):
    args = scene_sets["keeper_close"]
    corners = np.array(robot_box_corners())
    c, s = np.cos(args[7])[:, None], np.sin(args[7])[:, None]
    world = np.stack([args[5][:, None] + c * corners[:, 0] - s * corners[:, 1],
                      args[6][:, None] + s * corners[:, 0] + c * corners[:, 1],
                      np.broadcast_to(corners[:, 2], c.shape[:1] + (8,))], axis=-1)
    z = CAM.world_to_camera(world, *args[:3])[..., 2]
    straddle = (z.min(axis=1) < CAM.near_m) & (z.max(axis=1) > CAM.near_m)
    ref = reference_project_features(CAM, *args, return_visible=True)
    assert (straddle & ref[3][:, 2]).sum() >= 20  # visible keepers cut by the near plane
    new = project_features(CAM, *args, return_visible=True)
    _assert_equal_features(new, ref, "keeper_close")


def test_compiled_features_equal_the_reference_at_the_edges_of_the_view():
    # The kernel skips a keeper or goal whose bounding sphere is wholly outside the view
    # (view culling); around the border bearings it must find what the full projection finds.
    rng = np.random.default_rng(7)
    n = 6000
    lx, ly, yaw = rng.uniform(-2, 1, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-0.5, 0.5, n)
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    d = rng.uniform(0.3, 3.0, n)  # keeper: bearing from just inside to well past the border
    bearing = yaw + side * (CAM.hfov_rad / 2 + rng.uniform(-0.2, 0.5, n))
    args = [lx, ly, yaw, lx + 0.5 * np.cos(yaw), ly + 0.5 * np.sin(yaw),
            lx + d * np.cos(bearing), ly + d * np.sin(bearing), rng.uniform(-np.pi, np.pi, n)]
    # ... and heading past the goal's sides too (the mouth at the view's edge)
    args[2] = np.where(rng.random(n) < 0.5, yaw, np.arctan2(-ly, GOAL_LINE_X_M - lx)
                       + side * (CAM.hfov_rad / 2 + rng.uniform(0.0, 0.6, n)))
    ref = reference_project_features(CAM, *args, return_visible=True)
    new = project_features(CAM, *args, return_visible=True)
    _assert_equal_features(new, ref, "view edges")
    assert 0.05 < ref[3][:, 2].mean() < 0.95 and 0.05 < ref[3][:, 1].mean() < 0.95


@pytest.mark.parametrize("camera", [
    CAM.with_resolution(640, 480),
    CameraModel(width=160, height=120, hfov_rad=math.radians(60.0), mount_x_m=0.05,
                mount_y_m=0.04, mount_z_m=0.30, pitch_rad=math.radians(10.0), near_m=0.05),
], ids=["640x480", "other-mount"])
def test_compiled_features_equal_the_reference_for_other_cameras(camera, scene_sets):
    for label, args in scene_sets.items():
        part = [a[:1500] for a in args]
        _assert_equal_features(project_features(camera, *part, return_visible=True),
                               reference_project_features(camera, *part, return_visible=True),
                               label)


def test_inputs_broadcast_and_convert_as_before(scene_sets):
    a = [v[:64] for v in scene_sets["shooting"]]
    cases = {
        "scalars": [float(v[0]) for v in a],
        "ints": [int(round(v[0])) for v in a],
        "one learner, many balls": [a[0][0], a[1][0], a[2][0], *a[3:]],
        "2-D": [v.reshape(8, 8) for v in a],
        "strided": [np.repeat(v, 2)[::2] for v in a],
        "float32": [v.astype(np.float32) for v in a],
    }
    for label, args in cases.items():
        _assert_equal_features(project_features(CAM, *args, return_visible=True),
                               reference_project_features(CAM, *args, return_visible=True), label)
    plain = project_features(CAM, *a)
    assert len(plain) == 3 and plain[0].shape == (64, 4)
    empty = project_features(CAM, *(v[:0] for v in a), return_visible=True)
    assert [e.shape for e in empty] == [(0, 4), (0, 11), (0, 5), (0, 3)]


def test_kernel_is_compiled_without_a_disk_cache_where_none_is_writable(monkeypatch):
    import spec.numba_jit as numba_jit

    calls = []

    class NoCacheNumba:  # what numba does when no cache directory is writable
        @staticmethod
        def njit(**options):
            calls.append(options["cache"])
            if options["cache"]:
                raise RuntimeError("cannot cache function 'f': no locator available for file")
            return lambda func: func

    monkeypatch.setattr(numba_jit, "numba", NoCacheNumba)
    compiled = numba_jit.jit(lambda x: x + 1)
    assert calls == [True, False] and compiled(1) == 2


def test_features_are_written_into_a_given_out_buffer_in_vector_order(scene_sets):
    args = [v[:500] for v in scene_sets["shooting"]]
    ball, goal, robot = project_features(CAM, *args)
    out = np.full((500, 20), np.nan)
    parts = project_features(CAM, *args, out=out)
    np.testing.assert_array_equal(out, np.concatenate([ball, goal, robot], axis=1))
    assert all(np.shares_memory(p, out) for p in parts)


@pytest.mark.parametrize("bad", [np.empty((10, 20)), np.empty((500, 19)),
                                 np.empty((500, 20), np.float32), np.empty((20, 500)).T],
                         ids=["rows", "columns", "float32", "not-contiguous"])
def test_a_wrong_out_buffer_is_a_clear_error(bad, scene_sets):
    args = [v[:500] for v in scene_sets["shooting"]]
    with pytest.raises(ValueError, match=r"out must be .*\(500, 20\)"):
        project_features(CAM, *args, out=bad)
