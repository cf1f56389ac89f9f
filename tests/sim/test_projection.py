"""The analytic projection against a brute-force ray caster, and its rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera import DEFAULT_CAMERA, CameraModel
from sim.field import (
    BALL_RADIUS_M,
    GOAL_LINE_X_M,
    ROBOT_CLEARANCE_M,
    ROBOT_HEIGHT_M,
    ROBOT_LENGTH_M,
    ROBOT_WIDTH_M,
    goal_mouth_corners,
    robot_box_corners,
)
from sim.projection import FEATURE_SIZES, MIN_AREA_FRAC, project_features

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
    assert [b.shape for b in batch[:3]] == [(n, FEATURE_SIZES[k]) for k in ("ball", "goal",
                                                                          "robot")]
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


# --- equivalence with the former numpy implementation (the oracle) ---------------------------
# The compiled kernel in sim.projection must reproduce, to rounding, the numpy implementation
# it replaced. That implementation is kept here verbatim (names prefixed _ref_; the only
# addition is the optional ``stats`` counters that show the edge cases were exercised).
# It is the oracle: do not "fix" it to match the package.
_GOAL_CORNERS = np.array(goal_mouth_corners(), dtype=float)  # (4, 3) world
_BOX_CORNERS = np.array(robot_box_corners(), dtype=float)  # (8, 3) robot frame
_BOX_FACES = np.array([
    [0, 1, 3, 2], [4, 5, 7, 6],  # bottom, top
    [0, 1, 5, 4], [2, 3, 7, 6],  # front, back
    [0, 2, 6, 4], [1, 3, 7, 5],  # left, right
])
# --- convex polygon helpers (vectorised; polygons may repeat vertices) ------------------------
def _ref_clip_polygons(poly: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip convex polygons to the half-space ``dist >= 0`` (Sutherland-Hodgman, batched).

    Args:
        poly: vertices in cyclic order, shape (..., M, D); repeated vertices are allowed.
        dist: signed distance of each vertex to the clipping plane, shape (..., M).

    Returns:
        ``(clipped, empty)``: vertices (..., M + 1, D), padded by repeating the first vertex,
        and a mask (...) of polygons that were clipped away entirely.
    """
    inside = dist >= 0
    n_in = inside.sum(axis=-1)
    m = poly.shape[-2]
    # Most polygons lie wholly on one side: pad those, clip only the rest (speed).
    out = np.concatenate([poly, poly[..., :1, :]], axis=-2)
    sel = (n_in > 0) & (n_in < m)
    if sel.any():
        p, dd, ins = poly[sel], dist[sel], inside[sel]
        nxt, dn = np.roll(p, -1, axis=-2), np.roll(dd, -1, axis=-1)
        cross = ins != (dn >= 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross, dd / (dd - dn), 0.0)
        hit = p + t[..., None] * (nxt - p)
        cand = np.stack([p, hit], axis=-2).reshape(p.shape[0], 2 * m, p.shape[-1])
        keep = np.stack([ins, cross], axis=-1).reshape(p.shape[0], 2 * m)
        order = np.argsort(~keep, axis=-1, kind="stable")[:, : m + 1]
        q = np.take_along_axis(cand, order[..., None], axis=-2)
        slot = np.arange(m + 1)
        q = np.where((slot < keep.sum(axis=-1)[:, None])[..., None], q, q[:, :1, :])
        out[sel] = q
    return out, n_in == 0


def _ref_clip_to_image(poly: np.ndarray, width: float, height: float):
    """Clip 2-D convex polygons (..., M, 2) to ``[0, W] x [0, H]``; returns (poly, empty)."""
    empty = np.zeros(poly.shape[:-2], dtype=bool)
    for axis, lim, sign in ((0, 0.0, 1), (0, width, -1), (1, 0.0, 1), (1, height, -1)):
        poly, e = _ref_clip_polygons(poly, sign * (poly[..., axis] - lim))
        empty |= e
    return poly, empty


def _ref_polygon_area_centroid(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed area (...) and centroid (..., 2) of 2-D polygons (..., M, 2) (shoelace)."""
    x, y = poly[..., 0], poly[..., 1]
    xn, yn = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum(axis=-1)
    sx = ((x + xn) * cr).sum(axis=-1) / 6.0
    sy = ((y + yn) * cr).sum(axis=-1) / 6.0
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.stack([sx, sy], axis=-1) / area[..., None]
    return area, np.nan_to_num(c)


def _ref_to_pixels(camera: CameraModel, pc: np.ndarray) -> np.ndarray:
    z = np.maximum(pc[..., 2], 1e-9)
    return np.stack([camera.cx + camera.fx * pc[..., 0] / z,
                     camera.cy + camera.fy * pc[..., 1] / z], axis=-1)


def _ref_normalise_xy(camera: CameraModel, uv: np.ndarray) -> np.ndarray:
    half = np.array([camera.width / 2, camera.height / 2])
    return (uv - half) / half


# --- the three objects ----------------------------------------------------------------------
def _ref_project_outlines(camera: CameraModel, learner_x, learner_y, learner_yaw, ball_x, ball_y,
                     keeper_x, keeper_y, keeper_yaw) -> dict[str, np.ndarray]:
    """The objects' outlines in pixels, before clipping to the image (shared by
    :func:`_ref_project_features` and the tests that draw synthetic images).

    All pose arguments broadcast to one shape and are flattened to N scenes (metres, rad).

    Returns:
        dict with
        ``ball_center`` (N, 2) px of the ellipse centre, ``ball_axes`` (N, 2) px semi-axes
        (along the radial direction from the image centre, across it), ``ball_angle`` (N,) rad
        of the major axis from +u, ``ball_ok`` (N,) the sphere is wholly in front of the camera,
        ``ball_depth`` (N,) m; ``goal_poly`` (N, 5, 2) px (near-plane clipped), ``goal_ok`` (N,);
        ``robot_faces`` (N, 6, 5, 2) px, ``robot_faces_ok`` (N, 6) facing and in front,
        ``robot_depth`` (N,) m of the keeper's centre.
    """
    args = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (
        learner_x, learner_y, learner_yaw, ball_x, ball_y, keeper_x, keeper_y, keeper_yaw)))
    lx, ly, lyaw, bx, by, kx, ky, kyaw = (a.reshape(-1) for a in args)
    n = lx.shape[0]
    near = camera.near_m
    out: dict[str, np.ndarray] = {}

    # Ball: the silhouette of a sphere is an ellipse with its major axis along the radial line.
    ball_w = np.stack([bx, by, np.full(n, BALL_RADIUS_M)], axis=-1)[:, None, :]
    c = camera.world_to_camera(ball_w, lx, ly, lyaw)[:, 0, :]
    d = np.linalg.norm(c, axis=-1)
    rho = np.hypot(c[:, 0], c[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_a = np.clip(BALL_RADIUS_M / d, 0.0, 1.0)
        cos_a = np.sqrt(1.0 - sin_a**2)
        cos_t, sin_t = c[:, 2] / d, rho / d
        denom = cos_t**2 - sin_a**2
        ok = (d > BALL_RADIUS_M) & (c[:, 2] > near) & (denom > 1e-6)
        denom = np.where(ok, denom, 1.0)
        r0 = sin_t * cos_t / denom
        a = sin_a * cos_a / denom
        b = sin_a / np.sqrt(denom)
        ex = np.where(rho > 1e-12, c[:, 0] / np.maximum(rho, 1e-12), 1.0)
        ey = np.where(rho > 1e-12, c[:, 1] / np.maximum(rho, 1e-12), 0.0)
    out["ball_center"] = np.stack([camera.cx + camera.fx * r0 * ex,
                                   camera.cy + camera.fy * r0 * ey], axis=-1)
    out["ball_axes"] = np.stack([a * camera.fx, b * camera.fx], axis=-1)
    out["ball_angle"] = np.arctan2(ey, ex)
    out["ball_ok"] = ok
    out["ball_depth"] = c[:, 2]

    # Goal mouth: a planar quadrilateral, clipped to the near plane.
    gc = camera.world_to_camera(_GOAL_CORNERS[None], lx, ly, lyaw)  # (N, 4, 3)
    gc, g_empty = _ref_clip_polygons(gc, gc[..., 2] - near)
    out["goal_poly"] = _ref_to_pixels(camera, gc)
    out["goal_ok"] = ~g_empty

    # Keeper box: the silhouette of a convex body is the union of its camera-facing faces.
    ck, sk = np.cos(kyaw)[:, None], np.sin(kyaw)[:, None]
    bw = np.stack([kx[:, None] + ck * _BOX_CORNERS[:, 0] - sk * _BOX_CORNERS[:, 1],
                   ky[:, None] + sk * _BOX_CORNERS[:, 0] + ck * _BOX_CORNERS[:, 1],
                   np.broadcast_to(_BOX_CORNERS[:, 2], (n, 8))], axis=-1)
    vc = camera.world_to_camera(bw, lx, ly, lyaw)  # (N, 8, 3)
    faces = vc[:, _BOX_FACES, :]  # (N, 6, 4, 3)
    centre = vc.mean(axis=1)[:, None, :]
    fc = faces.mean(axis=2)
    normal = np.cross(faces[:, :, 1] - faces[:, :, 0], faces[:, :, 3] - faces[:, :, 0])
    outward = np.sign(np.einsum("nfk,nfk->nf", normal, fc - centre))
    facing = np.einsum("nfk,nfk->nf", normal * outward[..., None], -fc) > 0
    faces, f_empty = _ref_clip_polygons(faces, faces[..., 2] - near)
    out["robot_faces"] = _ref_to_pixels(camera, faces)
    out["robot_faces_ok"] = facing & ~f_empty
    out["robot_depth"] = centre[:, 0, 2]
    return out


def _ref_point_in_convex(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Whether points (..., 2) lie in convex polygons (..., M, 2) of either orientation."""
    e = np.roll(poly, -1, axis=-2) - poly
    w = p[..., None, :] - poly
    cr = e[..., 0] * w[..., 1] - e[..., 1] * w[..., 0]
    return np.all(cr >= -1e-9, axis=-1) | np.all(cr <= 1e-9, axis=-1)


def _ref_project_features(camera: CameraModel, learner_x, learner_y, learner_yaw, ball_x, ball_y,
                     keeper_x, keeper_y, keeper_yaw, *, return_visible: bool = False,
                     stats: dict | None = None):
    """Ground-truth features of N scenes (layout, normalisation and rules: module docstring).

    Args:
        camera: the learner's camera model (its resolution matters only for the visibility
            threshold's pixel rounding, not for the normalised values).
        learner_x, learner_y, learner_yaw: learner pose(s), m and rad (world frame).
        ball_x, ball_y: ball centre(s) on the ground, m.
        keeper_x, keeper_y, keeper_yaw: keeper pose(s), m and rad.
        return_visible: also return a (N, 3) bool array (ball, goal, robot visible).

    Returns:
        ``(ball (N, 4), goal (N, 11), robot (N, 5))`` float arrays, all-zero rows for objects
        not in view; plus the visibility array when ``return_visible``.
    """
    o = _ref_project_outlines(camera, learner_x, learner_y, learner_yaw, ball_x, ball_y,
                         keeper_x, keeper_y, keeper_yaw)
    w, h = float(camera.width), float(camera.height)
    img_area = w * h
    n = o["ball_ok"].shape[0]

    # Robot: sum of the clipped facing faces.
    faces, f_empty = _ref_clip_to_image(o["robot_faces"], w, h)
    fok = o["robot_faces_ok"] & ~f_empty
    f_area, f_c = _ref_polygon_area_centroid(faces)
    f_area = np.where(fok, np.abs(f_area), 0.0)
    r_area = f_area.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r_c = np.nan_to_num((f_area[..., None] * f_c).sum(axis=1) / r_area[:, None])
    used = np.broadcast_to(fok[..., None], faces.shape[:3])
    lo = np.stack([np.where(used, faces[..., k], np.inf).reshape(n, -1).min(axis=1)
                   for k in (0, 1)], axis=1)  # per coordinate: much faster than axis=(1, 2)
    hi = np.stack([np.where(used, faces[..., k], -np.inf).reshape(n, -1).max(axis=1)
                   for k in (0, 1)], axis=1)
    lo, hi = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
    r_vis = r_area >= MIN_AREA_FRAC * img_area
    # A keeper whose whole in-image silhouette lies inside the nearer ball's ellipse is hidden.
    cand = np.nonzero(r_vis & o["ball_ok"] & (o["ball_depth"] < o["robot_depth"]))[0]
    if cand.size:
        ang = o["ball_angle"][cand]
        e = np.stack([np.cos(ang), np.sin(ang)], axis=-1)[:, None, None, :]
        d = faces[cand] - o["ball_center"][cand][:, None, None, :]
        ax = o["ball_axes"][cand] + 1.0  # within a pixel of the outline counts as covered
        q = ((d * e).sum(-1) / ax[:, 0, None, None]) ** 2 + (
            (d[..., 1] * e[..., 0] - d[..., 0] * e[..., 1]) / ax[:, 1, None, None]) ** 2
        covered = np.all((q <= 1.0) | ~fok[cand][..., None], axis=(1, 2))
        r_vis[cand[covered]] = False
        if stats is not None:
            stats["keeper_covered"] = int(covered.sum())
    robot = np.concatenate([(r_area / img_area)[:, None], _ref_normalise_xy(camera, r_c),
                            ((hi[:, 0] - lo[:, 0]) / w)[:, None],
                            ((hi[:, 1] - lo[:, 1]) / h)[:, None]], axis=1)
    robot[~r_vis] = 0.0

    # Goal: the clipped mouth polygon and its diagonal-extreme vertices.
    gp, g_empty = _ref_clip_to_image(o["goal_poly"], w, h)
    g_area, g_c = _ref_polygon_area_centroid(gp)
    g_area = np.where(o["goal_ok"] & ~g_empty, np.abs(g_area), 0.0)
    g_vis = g_area >= MIN_AREA_FRAC * img_area
    gx = _ref_normalise_xy(camera, gp)
    s, t = gx[..., 0] + gx[..., 1], gx[..., 0] - gx[..., 1]
    picks = [np.argmin(s, axis=1), np.argmax(t, axis=1), np.argmax(s, axis=1),
             np.argmin(t, axis=1)]
    rows = np.arange(n)
    corners = np.concatenate([gx[rows, k] for k in picks], axis=1)
    goal = np.concatenate([(g_area / img_area)[:, None], _ref_normalise_xy(camera, g_c), corners],
                          axis=1)
    goal[~g_vis] = 0.0

    # Ball: whole ellipse; visible if its centre is in the image and not behind the keeper.
    bc, (ba, bb) = o["ball_center"], o["ball_axes"].T
    inside = (bc[:, 0] >= 0) & (bc[:, 0] <= w) & (bc[:, 1] >= 0) & (bc[:, 1] <= h)
    behind = o["ball_depth"] > o["robot_depth"]
    hidden = np.zeros(n, dtype=bool)
    cand = np.nonzero(behind & r_vis & inside & o["ball_ok"])[0]  # only these can be hidden
    if cand.size:
        hidden[cand] = np.any(fok[cand] & _ref_point_in_convex(bc[cand, None, :], faces[cand]),
                              axis=1)
    b_vis = o["ball_ok"] & inside & ~hidden
    if stats is not None:
        gpo = o["goal_poly"]
        out_g = (gpo[..., 0] < 0) | (gpo[..., 0] > w) | (gpo[..., 1] < 0) | (gpo[..., 1] > h)
        rf = o["robot_faces"]
        out_r = (rf[..., 0] < 0) | (rf[..., 0] > w) | (rf[..., 1] < 0) | (rf[..., 1] > h)
        out_r = (out_r & o["robot_faces_ok"][..., None]).any(axis=(1, 2))
        amax = o["ball_axes"].max(axis=1)
        cut = ((bc[:, 0] - amax < 0) | (bc[:, 0] + amax > w) | (bc[:, 1] - amax < 0)
               | (bc[:, 1] + amax > h))
        stats.update(
            ball_hidden=int(hidden.sum()), ball_behind_camera=int((o["ball_depth"] < 0).sum()),
            ball_cut=int((b_vis & cut).sum()),
            goal_cut=int((g_vis & out_g.any(axis=1)).sum()),
            goal_behind_camera=int((~o["goal_ok"]).sum()),
            keeper_cut=int((r_vis & out_r).sum()),
            **{k: int(v.sum()) for k, v in (("ball", b_vis), ("goal", g_vis), ("robot", r_vis))})
    ball = np.stack([np.pi * ba * bb / img_area, *_ref_normalise_xy(camera, bc).T,
                     np.sqrt(ba * bb) / w], axis=1)
    ball[~b_vis] = 0.0

    if return_visible:
        return ball, goal, robot, np.stack([b_vis, g_vis, r_vis], axis=1)
    return ball, goal, robot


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
        ref = _ref_project_features(CAM, *args, return_visible=True, stats=stats)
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
    ref = _ref_project_features(CAM, *args, return_visible=True)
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
    ref = _ref_project_features(CAM, *args, return_visible=True)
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
                               _ref_project_features(camera, *part, return_visible=True),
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
                               _ref_project_features(CAM, *args, return_visible=True), label)
    plain = project_features(CAM, *a)
    assert len(plain) == 3 and plain[0].shape == (64, 4)
    empty = project_features(CAM, *(v[:0] for v in a), return_visible=True)
    assert [e.shape for e in empty] == [(0, 4), (0, 11), (0, 5), (0, 3)]


def test_kernel_is_compiled_without_a_disk_cache_where_none_is_writable(monkeypatch):
    import sim.numba_jit as numba_jit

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
