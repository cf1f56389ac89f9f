"""Analytic ground-truth image features: the ball sphere, the goal mouth and the keeper's box
projected through the camera model, batched over N scenes.

Implementation: :func:`project_features` is one numba-compiled loop over scenes
(``_features_kernel``; 7-10 M scenes/s on one core, benchmarks/bench_projection.py; ~110 ns
per scene of random driving, ~225 ns per scene of training, where the goal and the keeper
are mostly in view). Numba rather than numpy because the numpy version (clip every polygon
of every scene, then mask) peaked at ~0.1 M scenes/s and the fast simulator needs several
million: per scene only the camera-facing faces are projected and only polygons that cross a
border are clipped, and a keeper or goal whose bounding sphere lies wholly outside the view
is not projected at all (view culling; exact: the culled objects are the ones the full
computation clips away). The kernel's helpers take no array arguments but the one scratch
buffer: numba reference-counts every array argument of a helper call with atomic operations
(they were ~30 % of the kernel's time). The kernel follows the numpy definition operation by
operation (same formulas, same vertex order); tests/sim/test_projection.py keeps that numpy
implementation as the oracle and checks equality (1e-9 relative, identical visibility) on
22,000 scenes with every edge case. The compiled code is cached on disk next to this file
(or not at all where that is read-only); the first call on a fresh install compiles for
~7-10 s, later processes load it in ~0.4 s.
:func:`project_outlines` / :func:`clip_to_image` stay numpy (drawing synthetic test images).

The features' layout, normalisation and out-of-view rule are :mod:`spec.features`; this
module computes them from poses. Perception (``perception/``) measures the same quantities
from pixels, and the fast simulator calls :func:`project_features` to produce the learner's
observations. How the projection decides visibility:
    * Ball: visible when the sphere is fully in front of the camera and the centre of its
      silhouette ellipse is inside the image, and that centre is not behind the keeper's
      silhouette (the keeper is nearer than the ball).
    * Goal and keeper: visible when their silhouette clipped to the image (and to the camera's
      near plane) has area ``>= MIN_AREA_FRAC`` of the image; the keeper also needs not to be
      wholly inside the silhouette of a nearer ball. The goal's silhouette is the mouth
      quadrilateral (:func:`spec.field.goal_mouth_corners`), the keeper's its chassis box
      (:func:`spec.field.robot_box_corners`).

Occlusion: the projection ignores partial occlusion of the goal and of the keeper (by the
keeper, the ball, the learner's own bumper at the image bottom): features describe the whole
silhouette. Perception is built to recover it (convex
hull, then the occluded corners by extending the visible edges). Only the ball's visibility
and the keeper's visibility use occlusion, as above.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim.camera import CameraModel
from spec.features import FEATURE_SLICES, MIN_AREA_FRAC, OBJECTS
from spec.field import BALL_RADIUS_M, goal_mouth_corners, robot_box_corners
from spec.numba_jit import jit

_GOAL_CORNERS = np.array(goal_mouth_corners(), dtype=float)  # (4, 3) world
_BOX_CORNERS = np.array(robot_box_corners(), dtype=float)  # (8, 3) robot frame
#: The box's faces as cyclic vertex indices into robot_box_corners() (index = 4*iz + 2*ix + iy).
_BOX_FACES = np.array([
    [0, 1, 3, 2], [4, 5, 7, 6],  # bottom, top
    [0, 1, 5, 4], [2, 3, 7, 6],  # front, back
    [0, 2, 6, 4], [1, 3, 7, 5],  # left, right
])


# --- convex polygon helpers (vectorised; polygons may repeat vertices) ------------------------
def clip_polygons(poly: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def clip_to_image(poly: np.ndarray, width: float, height: float):
    """Clip 2-D convex polygons (..., M, 2) to ``[0, W] x [0, H]``; returns (poly, empty)."""
    empty = np.zeros(poly.shape[:-2], dtype=bool)
    for axis, lim, sign in ((0, 0.0, 1), (0, width, -1), (1, 0.0, 1), (1, height, -1)):
        poly, e = clip_polygons(poly, sign * (poly[..., axis] - lim))
        empty |= e
    return poly, empty


def _to_pixels(camera: CameraModel, pc: np.ndarray) -> np.ndarray:
    z = np.maximum(pc[..., 2], 1e-9)
    return np.stack([camera.cx + camera.fx * pc[..., 0] / z,
                     camera.cy + camera.fy * pc[..., 1] / z], axis=-1)


# --- the three objects ----------------------------------------------------------------------
def project_outlines(camera: CameraModel, learner_x, learner_y, learner_yaw, ball_x, ball_y,
                     keeper_x, keeper_y, keeper_yaw) -> dict[str, np.ndarray]:
    """The objects' outlines in pixels, before clipping to the image (shared by
    :func:`project_features` and the tests that draw synthetic images).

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
    gc, g_empty = clip_polygons(gc, gc[..., 2] - near)
    out["goal_poly"] = _to_pixels(camera, gc)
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
    faces, f_empty = clip_polygons(faces, faces[..., 2] - near)
    out["robot_faces"] = _to_pixels(camera, faces)
    out["robot_faces_ok"] = facing & ~f_empty
    out["robot_depth"] = centre[:, 0, 2]
    return out


# --- the compiled per-scene kernel (see the module docstring) ----------------------------------
#: Face f faces a camera at keeper-frame position p when ``_FACE_SIGN[f] * (p[_FACE_AXIS[f]] -
#: _FACE_VALUE[f]) > 0``: the numpy version's normal test, except for a camera exactly in a
#: face's plane (that face is edge-on: no area, its outline lies on the other faces').
_FACE_AXIS = np.array([int(np.flatnonzero(np.ptp(_BOX_CORNERS[fc], axis=0) == 0)[0])
                       for fc in _BOX_FACES])
_FACE_VALUE = np.array([_BOX_CORNERS[fc[0], a] for fc, a in zip(_BOX_FACES, _FACE_AXIS)])
_FACE_SIGN = np.sign(_FACE_VALUE - _BOX_CORNERS.mean(axis=0)[_FACE_AXIS])
_MAXV = 16  # vertices of a clipped polygon: 4 + 1 (near plane) + 4 (image borders) <= 9

#: Bounding spheres (centre, radius; m) of the keeper's box (centre in its frame: on its
#: vertical axis, so no heading is needed) and of the goal mouth (world frame), for the
#: kernel's view culling: a sphere wholly beyond a border of the view (or behind the near
#: plane), by _CULL_MARGIN_M more than its radius, holds nothing that could reach the image,
#: so the object is "not visible" without projecting it, which is what the full computation
#: finds there too (every polygon clipped away: area 0 < the visibility threshold). The
#: margin is many orders above the rounding of the clipped vertices (~1e-15 m).
_BOX_MID_Z = float(_BOX_CORNERS[:, 2].mean())
_BOX_RADIUS = float(np.sqrt((_BOX_CORNERS[:, 0] ** 2 + _BOX_CORNERS[:, 1] ** 2
                             + (_BOX_CORNERS[:, 2] - _BOX_MID_Z) ** 2).max()))
_GOAL_MID = _GOAL_CORNERS.mean(axis=0)
_GOAL_RADIUS = float(np.sqrt(((_GOAL_CORNERS - _GOAL_MID) ** 2).sum(axis=1)).max())
_CULL_MARGIN_M = 1e-6


@numba.njit(inline="always")
def _beyond_view(x, y, z, r, near, cx, cy, fx, fy, w, h, nl, nr, nt, nb):
    """A sphere (camera-frame centre ``x, y, z``, radius ``r`` m) lies wholly behind the near
    plane, or wholly on the outer side of one image border's plane through the camera
    (u < 0: ``fx x + cx z < 0``; u > W; v < 0; v > H); ``nl .. nb``: the four planes'
    normal lengths."""
    return (z + r < near or fx * x + cx * z < -r * nl or fx * x + (cx - w) * z > r * nr
            or fy * y + cy * z < -r * nt or fy * y + (cy - h) * z > r * nb)


_jit = jit


@numba.njit(inline="always")
def _cam_frame(px, py, pz, camx, camy, camz, c, s, cp, sp):
    # sim.camera.CameraModel.world_to_camera for one point, the same operations.
    dx, dy, dz = px - camx, py - camy, pz - camz
    f = c * dx + s * dy
    l = -s * dx + c * dy
    return -l, -(sp * f + cp * dz), cp * f - sp * dz


# Scratch rows of the kernel's (_NROWS, _MAXV) buffer (row indices, so no array views are made):
# working rows, then the goal's clipped polygon (_GU, _GV) and each keeper face's (_FU + f,
# _FV + f). One array, because numba reference-counts every array argument of a helper with
# atomic operations on each call.
_X, _Y, _Z, _NX, _NY, _NZ, _DIST, _AU, _AV, _BU, _BV, _GU, _GV = range(13)
_FU, _FV = 13, 19
_NROWS = 25


@_jit
def _polygon_to_image(buf, k, near, cx, cy, fx, fy, w, h, ou, ov):
    """Camera-frame polygon (k vertices in rows _X, _Y, _Z of buf) -> near-plane clip ->
    pixels -> image clip, result in rows ou, ov of buf. Returns its vertex count, or -1
    when clipped away entirely."""
    n_in = 0
    for i in range(k):
        d = buf[_Z, i] - near
        buf[_DIST, i] = d
        if d >= 0:
            n_in += 1
    if n_in == 0:
        return -1
    rx, ry, rz = _X, _Y, _Z
    if n_in < k:  # 3-D clip into rows _NX, _NY, _NZ
        m = 0
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            di, dj = buf[_DIST, i], buf[_DIST, j]
            ins = di >= 0
            if ins:
                buf[_NX, m], buf[_NY, m], buf[_NZ, m] = buf[_X, i], buf[_Y, i], buf[_Z, i]
                m += 1
            if ins != (dj >= 0):
                t = di / (di - dj)
                buf[_NX, m] = buf[_X, i] + t * (buf[_X, j] - buf[_X, i])
                buf[_NY, m] = buf[_Y, i] + t * (buf[_Y, j] - buf[_Y, i])
                buf[_NZ, m] = buf[_Z, i] + t * (buf[_Z, j] - buf[_Z, i])
                m += 1
        k = m
        rx, ry, rz = _NX, _NY, _NZ
    for i in range(k):  # _to_pixels
        z = max(buf[rz, i], 1e-9)
        buf[_AU, i] = cx + fx * buf[rx, i] / z
        buf[_AV, i] = cy + fy * buf[ry, i] / z
    umin = vmin = np.inf  # the image clip's bounding-box tests (see _clip_image_stages)
    umax = vmax = -np.inf
    for i in range(k):
        u, v = buf[_AU, i], buf[_AV, i]
        umin, umax = min(umin, u), max(umax, u)
        vmin, vmax = min(vmin, v), max(vmax, v)
    if umax < 0.0 or umin > w or vmax < 0.0 or vmin > h:
        return -1
    if not (umin >= 0.0 and umax <= w and vmin >= 0.0 and vmax <= h):
        return _clip_image_stages(buf, k, w, h, ou, ov)
    for i in range(k):
        buf[ou, i], buf[ov, i] = buf[_AU, i], buf[_AV, i]
    return k


@_jit
def _clip_image_stages(buf, k, w, h, ou, ov):
    """The pixel polygon in rows _AU, _AV of buf clipped to ``[0, W] x [0, H]`` (borders
    u >= 0, u <= W, v >= 0, v <= H in this order, as clip_to_image) into rows ou, ov of buf,
    ping-ponging between rows A and B of buf. Returns its vertex count, or -1 when clipped
    away entirely.

    Its callers first take the polygon's bounding box: wholly beyond one border, it is
    clipped away (-1: what the clip stage of that border finds, to rounding of earlier
    cuts); wholly inside, it is copied; only a polygon that crosses a border comes here.
    Those tests and each Sutherland-Hodgman step are written out, not helpers: numba
    reference-counts an inlined helper's array arguments with atomic operations on every
    call (~30 % of the kernel's time on training scenes before)."""
    ru, rv = _AU, _AV
    for stage in range(4):
        axis = stage // 2
        lim = 0.0 if stage % 2 == 0 else (w if axis == 0 else h)
        neg = stage % 2 == 1  # inside: >= lim, or <= lim when neg
        wu, wv = (_BU, _BV) if ru == _AU else (_AU, _AV)
        n_in = 0
        for i in range(k):
            d = buf[ru if axis == 0 else rv, i] - lim
            if neg:
                d = -d
            buf[_DIST, i] = d
            if d >= 0:
                n_in += 1
        if n_in == 0:
            return -1
        if n_in == k:
            continue
        m = 0  # the cut polygon into rows (wu, wv)
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            di, dj = buf[_DIST, i], buf[_DIST, j]
            ins = di >= 0
            if ins:
                buf[wu, m], buf[wv, m] = buf[ru, i], buf[rv, i]
                m += 1
            if ins != (dj >= 0):
                t = di / (di - dj)
                buf[wu, m] = buf[ru, i] + t * (buf[ru, j] - buf[ru, i])
                buf[wv, m] = buf[rv, i] + t * (buf[rv, j] - buf[rv, i])
                m += 1
        k = m
        ru, rv = wu, wv
    for i in range(k):
        buf[ou, i], buf[ov, i] = buf[ru, i], buf[rv, i]
    return k


@numba.njit(inline="always")
def _area_centroid(buf, ru, rv, k):
    """Signed shoelace area and centroid (0, 0 when the area is 0) of the k-gon in rows ru,
    rv of buf."""
    a = sx = sy = 0.0
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        cr = buf[ru, i] * buf[rv, j] - buf[ru, j] * buf[rv, i]
        a += cr
        sx += (buf[ru, i] + buf[ru, j]) * cr
        sy += (buf[rv, i] + buf[rv, j]) * cr
    a *= 0.5
    if a == 0.0:
        return a, 0.0, 0.0
    return a, sx / 6.0 / a, sy / 6.0 / a


@_jit
def _features_kernel(lx, ly, lyaw, bx, by, kx, ky, kyaw, p, feat, vis, only):
    # feat: (N, 20) rows ball 0:4, goal 4:15, robot 15:20 (the fast simulator's layout);
    # only: (N,) bool, the scenes to project (the others' rows are left as they are), or
    # (0,): all of them
    every = only.shape[0] == 0
    cx, cy, fx, fy, w, h, mx, my, mz, cp, sp, near, thr, radius = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13])
    hw, hh, img_area = w / 2, h / 2, w * h
    buf = np.empty((_NROWS, _MAXV))
    fk = np.empty(6, np.int64)
    vc = np.empty((8, 5))  # camera frame x, y, z and pixel u, v (when z >= near)
    nl, nr = np.sqrt(fx * fx + cx * cx), np.sqrt(fx * fx + (cx - w) * (cx - w))
    nt, nb = np.sqrt(fy * fy + cy * cy), np.sqrt(fy * fy + (cy - h) * (cy - h))
    rk, rg = _BOX_RADIUS + _CULL_MARGIN_M, _GOAL_RADIUS + _CULL_MARGIN_M
    k_yaw, k_cos, k_sin = np.nan, 1.0, 0.0
    for n in range(lx.shape[0]):
        if not every and not only[n]:
            continue
        c, s = np.cos(lyaw[n]), np.sin(lyaw[n])
        camx = lx[n] + c * mx - s * my
        camy = ly[n] + s * mx + c * my

        # Ball: the sphere's silhouette ellipse (project_outlines).
        b0, b1, b2 = _cam_frame(bx[n], by[n], radius, camx, camy, mz, c, s, cp, sp)
        d = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        rho = np.sqrt(b0 * b0 + b1 * b1)
        sin_a = min(max(radius / d, 0.0), 1.0)
        cos_a = np.sqrt(1.0 - sin_a**2)
        cos_t, sin_t = b2 / d, rho / d
        denom = cos_t**2 - sin_a**2
        ball_ok = (d > radius) and (b2 > near) and (denom > 1e-6)
        if not ball_ok:
            denom = 1.0
        r0 = sin_t * cos_t / denom
        ba = sin_a * cos_a / denom * fx
        bb = sin_a / np.sqrt(denom) * fx
        if rho > 1e-12:
            ex, ey = b0 / max(rho, 1e-12), b1 / max(rho, 1e-12)
        else:
            ex, ey = 1.0, 0.0
        bcu, bcv = cx + fx * r0 * ex, cy + fy * r0 * ey

        # Keeper: camera-facing faces of the box, each clipped (near plane, image).
        robot_depth = 0.0
        all_front = True
        all_behind = True
        ck = sk = 0.0
        k0, k1, k2 = _cam_frame(kx[n], ky[n], _BOX_MID_Z, camx, camy, mz, c, s, cp, sp)
        culled = _beyond_view(k0, k1, k2, rk, near, cx, cy, fx, fy, w, h, nl, nr, nt, nb)
        if not culled:
            if kyaw[n] != k_yaw:  # the keeper's heading rarely changes: reuse cos, sin
                k_yaw, k_cos, k_sin = kyaw[n], np.cos(kyaw[n]), np.sin(kyaw[n])
            ck, sk = k_cos, k_sin
            for j in range(8):
                v0, v1, v2 = _cam_frame(
                    kx[n] + ck * _BOX_CORNERS[j, 0] - sk * _BOX_CORNERS[j, 1],
                    ky[n] + sk * _BOX_CORNERS[j, 0] + ck * _BOX_CORNERS[j, 1],
                    _BOX_CORNERS[j, 2], camx, camy, mz, c, s, cp, sp)
                vc[j, 0], vc[j, 1], vc[j, 2] = v0, v1, v2
                robot_depth += v2
                if v2 >= near:  # then _to_pixels of this vertex, done once
                    vc[j, 3], vc[j, 4] = cx + fx * v0 / v2, cy + fy * v1 / v2
                else:
                    all_front = False
                all_behind = all_behind and not v2 >= near
            robot_depth = robot_depth / 8
        r_area = rcu = rcv = 0.0
        lo_u = lo_v = np.inf
        hi_u = hi_v = -np.inf
        any_face = False
        for f in range(6):
            fk[f] = -1
        if culled:
            skip = True
        elif all_front:  # a box wholly beyond one image border has no face in view
            umin = vmin = np.inf
            umax = vmax = -np.inf
            for j in range(8):
                umin, umax = min(umin, vc[j, 3]), max(umax, vc[j, 3])
                vmin, vmax = min(vmin, vc[j, 4]), max(vmax, vc[j, 4])
            skip = umax < 0.0 or umin > w or vmax < 0.0 or vmin > h
        else:
            skip = all_behind  # every face is cut away by the near plane
        # The camera in the keeper's frame: a face faces it when it is beyond the face's plane.
        dxk, dyk = camx - kx[n], camy - ky[n]
        pk0, pk1 = ck * dxk + sk * dyk, -sk * dxk + ck * dyk
        for f in range(6):
            if skip:
                break
            ax = _FACE_AXIS[f]
            pf = pk0 if ax == 0 else (pk1 if ax == 1 else mz)
            if not _FACE_SIGN[f] * (pf - _FACE_VALUE[f]) > 0:
                continue
            front = True
            inside = True
            for j in range(4):
                vj = _BOX_FACES[f, j]
                front = front and vc[vj, 2] >= near
                if front:
                    u, v = vc[vj, 3], vc[vj, 4]
                    buf[_AU, j], buf[_AV, j] = u, v
                    inside = inside and u >= 0.0 and u <= w and v >= 0.0 and v <= h
            if front and inside:  # the common case: no clipping, straight to the sums
                for j in range(4):
                    u, v = buf[_AU, j], buf[_AV, j]
                    buf[_FU + f, j], buf[_FV + f, j] = u, v
                    lo_u, hi_u = min(lo_u, u), max(hi_u, u)
                    lo_v, hi_v = min(lo_v, v), max(hi_v, v)
                fk[f] = 4
                any_face = True
                a, fcu, fcv = _area_centroid(buf, _FU + f, _FV + f, 4)
                a = abs(a)
                r_area += a
                rcu += a * fcu
                rcv += a * fcv
                continue
            if front:
                # the image clip (bounding box first, see _clip_image_stages)
                umin = vmin = np.inf
                umax = vmax = -np.inf
                for i in range(4):
                    u, v = buf[_AU, i], buf[_AV, i]
                    umin, umax = min(umin, u), max(umax, u)
                    vmin, vmax = min(vmin, v), max(vmax, v)
                if umax < 0.0 or umin > w or vmax < 0.0 or vmin > h:
                    k = -1
                elif not (umin >= 0.0 and umax <= w and vmin >= 0.0 and vmax <= h):
                    k = _clip_image_stages(buf, 4, w, h, _FU + f, _FV + f)
                else:
                    for i in range(4):
                        buf[_FU + f, i], buf[_FV + f, i] = buf[_AU, i], buf[_AV, i]
                    k = 4
            else:
                for j in range(4):
                    vj = _BOX_FACES[f, j]
                    buf[_X, j], buf[_Y, j], buf[_Z, j] = vc[vj, 0], vc[vj, 1], vc[vj, 2]
                k = _polygon_to_image(buf, 4, near, cx, cy, fx, fy, w, h, _FU + f, _FV + f)
            if k < 0:
                continue
            fk[f] = k
            any_face = True
            a, fcu, fcv = _area_centroid(buf, _FU + f, _FV + f, k)
            a = abs(a)
            r_area += a
            rcu += a * fcu
            rcv += a * fcv
            for j in range(k):
                lo_u, hi_u = min(lo_u, buf[_FU + f, j]), max(hi_u, buf[_FU + f, j])
                lo_v, hi_v = min(lo_v, buf[_FV + f, j]), max(hi_v, buf[_FV + f, j])
        if r_area != 0.0:
            rcu, rcv = rcu / r_area, rcv / r_area
        else:
            rcu = rcv = 0.0
        if not any_face:
            lo_u = lo_v = hi_u = hi_v = 0.0
        r_vis = r_area >= thr
        if r_vis and ball_ok and b2 < robot_depth:
            # Hidden when every in-image silhouette vertex is inside the nearer ball's ellipse.
            c0, c1 = ex, ey  # = cos, sin of the major axis' angle (to rounding)
            ax0, ax1 = ba + 1.0, bb + 1.0
            covered = True
            for f in range(6):
                for j in range(fk[f]):
                    du, dv = buf[_FU + f, j] - bcu, buf[_FV + f, j] - bcv
                    if ((du * c0 + dv * c1) / ax0) ** 2 + ((dv * c0 - du * c1) / ax1) ** 2 > 1.0:
                        covered = False
                        break
                if not covered:
                    break
            if covered:
                r_vis = False
        if r_vis:
            feat[n, 15] = r_area / img_area
            feat[n, 16], feat[n, 17] = (rcu - hw) / hw, (rcv - hh) / hh
            feat[n, 18], feat[n, 19] = (hi_u - lo_u) / w, (hi_v - lo_v) / h
        else:
            for j in range(5):
                feat[n, 15 + j] = 0.0

        # Goal: the mouth clipped to the image, its area, centroid and diagonal extremes.
        g0, g1, g2 = _cam_frame(_GOAL_MID[0], _GOAL_MID[1], _GOAL_MID[2], camx, camy, mz, c,
                                s, cp, sp)
        k = -1  # culled: wholly out of view
        if not _beyond_view(g0, g1, g2, rg, near, cx, cy, fx, fy, w, h, nl, nr, nt, nb):
            front = True
            for j in range(4):
                g0, g1, g2 = _cam_frame(_GOAL_CORNERS[j, 0], _GOAL_CORNERS[j, 1],
                                        _GOAL_CORNERS[j, 2], camx, camy, mz, c, s, cp, sp)
                buf[_X, j], buf[_Y, j], buf[_Z, j] = g0, g1, g2
                front = front and g2 >= near
                if front:  # _to_pixels
                    buf[_AU, j], buf[_AV, j] = cx + fx * g0 / g2, cy + fy * g1 / g2
            if front:
                # the image clip (bounding box first, see _clip_image_stages)
                umin = vmin = np.inf
                umax = vmax = -np.inf
                for i in range(4):
                    u, v = buf[_AU, i], buf[_AV, i]
                    umin, umax = min(umin, u), max(umax, u)
                    vmin, vmax = min(vmin, v), max(vmax, v)
                if umax < 0.0 or umin > w or vmax < 0.0 or vmin > h:
                    k = -1
                elif not (umin >= 0.0 and umax <= w and vmin >= 0.0 and vmax <= h):
                    k = _clip_image_stages(buf, 4, w, h, _GU, _GV)
                else:
                    for i in range(4):
                        buf[_GU, i], buf[_GV, i] = buf[_AU, i], buf[_AV, i]
                    k = 4
            else:
                k = _polygon_to_image(buf, 4, near, cx, cy, fx, fy, w, h, _GU, _GV)
        g_area = gcu = gcv = 0.0
        if k >= 0:
            g_area, gcu, gcv = _area_centroid(buf, _GU, _GV, k)
            g_area = abs(g_area)
        g_vis = g_area >= thr
        if g_vis:
            feat[n, 4] = g_area / img_area
            feat[n, 5], feat[n, 6] = (gcu - hw) / hw, (gcv - hh) / hh
            best_s_lo, best_t_hi, best_s_hi, best_t_lo = np.inf, -np.inf, -np.inf, np.inf
            i_tl = i_tr = i_br = i_bl = 0
            for j in range(k):
                gx, gy = (buf[_GU, j] - hw) / hw, (buf[_GV, j] - hh) / hh
                buf[_GU, j], buf[_GV, j] = gx, gy
                sj, tj = gx + gy, gx - gy
                if sj < best_s_lo:
                    best_s_lo, i_tl = sj, j
                if tj > best_t_hi:
                    best_t_hi, i_tr = tj, j
                if sj > best_s_hi:
                    best_s_hi, i_br = sj, j
                if tj < best_t_lo:
                    best_t_lo, i_bl = tj, j
            for slot, j in enumerate((i_tl, i_tr, i_br, i_bl)):
                feat[n, 7 + 2 * slot], feat[n, 8 + 2 * slot] = buf[_GU, j], buf[_GV, j]
        else:
            for j in range(11):
                feat[n, 4 + j] = 0.0

        # Ball: visible if the ellipse centre is in the image and not behind the keeper.
        b_vis = ball_ok and (bcu >= 0) and (bcu <= w) and (bcv >= 0) and (bcv <= h)
        if b_vis and r_vis and b2 > robot_depth:
            for f in range(6):
                k = fk[f]
                if k < 0:
                    continue
                pos = neg = True  # all edge cross products >= -1e-9 / <= 1e-9
                for j in range(k):
                    jn = j + 1 if j + 1 < k else 0
                    cr = ((buf[_FU + f, jn] - buf[_FU + f, j]) * (bcv - buf[_FV + f, j])
                          - (buf[_FV + f, jn] - buf[_FV + f, j]) * (bcu - buf[_FU + f, j]))
                    pos = pos and cr >= -1e-9
                    neg = neg and cr <= 1e-9
                if pos or neg:
                    b_vis = False
                    break
        if b_vis:
            feat[n, 0] = np.pi * ba * bb / img_area
            feat[n, 1], feat[n, 2] = (bcu - hw) / hw, (bcv - hh) / hh
            feat[n, 3] = np.sqrt(ba * bb) / w
        else:
            for j in range(4):
                feat[n, j] = 0.0
        vis[n, 0], vis[n, 1], vis[n, 2] = b_vis, g_vis, r_vis


def _camera_params(camera: CameraModel) -> np.ndarray:
    w, h = float(camera.width), float(camera.height)
    return np.array([camera.cx, camera.cy, camera.fx, camera.fy, w, h, camera.mount_x_m,
                     camera.mount_y_m, camera.mount_z_m, math.cos(camera.pitch_rad),
                     math.sin(camera.pitch_rad), camera.near_m, MIN_AREA_FRAC * (w * h),
                     BALL_RADIUS_M])


def camera_params(camera: CameraModel) -> np.ndarray:
    """The camera as the kernel's parameter vector (for :func:`features_into`)."""
    return _camera_params(camera)


_EVERY = np.zeros(0, dtype=np.bool_)  #: the kernel's ``only`` for "every scene"


def features_into(params: np.ndarray, lx, ly, lyaw, bx, by, kx, ky, kyaw, out: np.ndarray,
                  vis: np.ndarray, only: np.ndarray | None = None) -> None:
    """:func:`project_features` without its argument handling, for callers that hold the
    poses as C-contiguous float64 ``(N,)`` arrays (the fast simulator): ``params`` from
    :func:`camera_params`, features into ``out`` ``(N, 20)`` float64 and visibility into
    ``vis`` ``(N, 3)`` bool (both C-contiguous). ``only``: ``(N,)`` bool, project just those
    scenes and leave the other rows of ``out`` and ``vis`` as they are (the fast simulator's
    finished trials, whose poses are frozen)."""
    _features_kernel(lx, ly, lyaw, bx, by, kx, ky, kyaw, params, out, vis,
                     _EVERY if only is None else only)


def project_features(camera: CameraModel, learner_x, learner_y, learner_yaw, ball_x, ball_y,
                     keeper_x, keeper_y, keeper_yaw, *, return_visible: bool = False,
                     out: np.ndarray | None = None):
    """Ground-truth features of N scenes (layout, normalisation and rules: module docstring).

    Compiled with numba (module docstring): the first call of a fresh install compiles it.

    Args:
        camera: the learner's camera model (its resolution matters only for the visibility
            threshold's pixel rounding, not for the normalised values).
        learner_x, learner_y, learner_yaw: learner pose(s), m and rad (world frame).
        ball_x, ball_y: ball centre(s) on the ground, m.
        keeper_x, keeper_y, keeper_yaw: keeper pose(s), m and rad.
            All eight broadcast to one shape, flattened to N scenes.
        return_visible: also return a (N, 3) bool array (ball, goal, robot visible).
        out: optional C-contiguous float64 (N, 20) array to write the features into, in the
            order ball 0:4, goal 4:15, robot 15:20 (the learner's feature vector), which
            saves concatenating the three parts.

    Returns:
        ``(ball (N, 4), goal (N, 11), robot (N, 5))`` float arrays, all-zero rows for objects
        not in view (column views of one (N, 20) array: ``out`` when given); plus the
        visibility array when ``return_visible``.
    """
    args = (learner_x, learner_y, learner_yaw, ball_x, ball_y, keeper_x, keeper_y, keeper_yaw)
    n = getattr(learner_x, "shape", None)
    if not (n is not None and len(n) == 1 and all(
            type(a) is np.ndarray and a.shape == n for a in args)):
        args = tuple(a.reshape(-1) for a in np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                                   for a in args)))
    args = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in args)
    n = args[0].shape[0]
    if out is None:
        out = np.empty((n, 20))
    elif not (isinstance(out, np.ndarray) and out.shape == (n, 20) and out.dtype == np.float64
              and out.flags.c_contiguous and out.flags.writeable):
        raise ValueError(
            f"out must be a writeable C-contiguous float64 array of shape ({n}, 20), got "
            f"{type(out).__name__} {getattr(out, 'shape', '')} {getattr(out, 'dtype', '')}; "
            "allocate it with np.empty((n, 20)) or leave it out")
    vis = np.empty((n, 3), dtype=np.bool_)
    _features_kernel(*args, _camera_params(camera), out, vis, _EVERY)
    ball, goal, robot = (out[:, FEATURE_SLICES[o]] for o in OBJECTS)
    if return_visible:
        return ball, goal, robot, vis
    return ball, goal, robot
