"""The former numpy implementation of :func:`sim.projection.project_features`, kept as the
oracle of the compiled kernel (``tests/sim/test_projection.py``) and as the "before" of
``benchmarks/bench_projection.py``.

The compiled kernel in :mod:`sim.projection` must reproduce, to rounding, the numpy
implementation it replaced. That implementation is kept here verbatim (helpers prefixed
``_ref_``; the only addition is the optional ``stats`` counters that show the edge cases were
exercised), except for the outlines and the polygon clipping to the image, which are the numpy
functions :mod:`sim.projection` keeps for drawing (:func:`~sim.projection.project_outlines`,
:func:`~sim.projection.clip_to_image`). It is the oracle: do not "fix" it to match the
kernel.
"""

from __future__ import annotations

import numpy as np

from sim.camera import CameraModel
from sim.projection import clip_to_image, project_outlines
from spec.features import MIN_AREA_FRAC


# --- convex polygon helpers (vectorised; polygons may repeat vertices) ------------------------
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


def _ref_normalise_xy(camera: CameraModel, uv: np.ndarray) -> np.ndarray:
    half = np.array([camera.width / 2, camera.height / 2])
    return (uv - half) / half


# --- the three objects ----------------------------------------------------------------------
def _ref_point_in_convex(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Whether points (..., 2) lie in convex polygons (..., M, 2) of either orientation."""
    e = np.roll(poly, -1, axis=-2) - poly
    w = p[..., None, :] - poly
    cr = e[..., 0] * w[..., 1] - e[..., 1] * w[..., 0]
    return np.all(cr >= -1e-9, axis=-1) | np.all(cr <= 1e-9, axis=-1)


def reference_project_features(camera: CameraModel, learner_x, learner_y, learner_yaw,
                               ball_x, ball_y, keeper_x, keeper_y, keeper_yaw, *,
                               return_visible: bool = False, stats: dict | None = None):
    """Ground-truth features of N scenes (layout, normalisation and rules: :mod:`sim.projection`).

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
    o = project_outlines(camera, learner_x, learner_y, learner_yaw, ball_x, ball_y,
                         keeper_x, keeper_y, keeper_yaw)
    w, h = float(camera.width), float(camera.height)
    img_area = w * h
    n = o["ball_ok"].shape[0]

    # Robot: sum of the clipped facing faces.
    faces, f_empty = clip_to_image(o["robot_faces"], w, h)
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
    gp, g_empty = clip_to_image(o["goal_poly"], w, h)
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
