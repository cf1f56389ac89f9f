"""The ball's silhouette fits on its outline rays, compiled (numba, :func:`spec.numba_jit.jit`).

Why compiled: a fit is a few passes over 50-400 outline rays, repeated for 2-8 iterations;
written in numpy it was ~25 small-array calls per iteration, each a few microseconds of
overhead, far more than its arithmetic. Here each fit is one call. The arithmetic is the
numpy version's, summed in index order: on 900 rendered scenes the features agreed to
6e-12. Measured on 300 rendered 320x240 scenes (thread CPU per frame, median of 12
interleaved passes): median 0.571 -> 0.496 ms, p99 1.025 -> 0.726 ms; the hardest tenth of
the frames (a ball cut by the border or the keeper) 25 % faster.

Both take ``rays``: (3, K) unit viewing rays (camera frame) of the outline points.
"""

from __future__ import annotations

import math

import numpy as np

from spec.numba_jit import jit

#: returned by a fit that failed: ``ok`` False, the rest meaningless
_FAILED = (False, 0.0, 0.0, 0.0, 0.0, False)


@jit
def fit_cone(rays: np.ndarray, f: float):
    """A sphere's silhouette cone (linear, 3 unknowns): the normal equations of
    ``ray . m = 1`` give ``m``; axis ``c = m / |m|``, half-angle ``acos(1 / |m|)``. Points
    well inside the fitted cone (angle < alpha - 1.5 px) were cut by an occluder: they are
    dropped and the cone refitted, up to 3 fits.

    Returns:
        ``(ok, cx, cy, cz, alpha, all_used)``: whether the fit succeeded, the unit axis, the
        half-angle (rad), whether no point was dropped.
    """
    k = rays.shape[1]
    keep = np.ones(k, np.bool_)
    cx = cy = cz = alpha = 0.0
    for _ in range(3):
        n = 0
        s00 = s01 = s02 = s11 = s12 = s22 = b0 = b1 = b2 = 0.0
        for j in range(k):
            if keep[j]:
                x, y, z = rays[0, j], rays[1, j], rays[2, j]
                n += 1
                s00 += x * x
                s01 += x * y
                s02 += x * z
                s11 += y * y
                s12 += y * z
                s22 += z * z
                b0 += x
                b1 += y
                b2 += z
        if n < 5:
            return _FAILED
        # Cramer's rule on the symmetric 3x3 system (well conditioned for a visible arc)
        c0 = s11 * s22 - s12 * s12
        c1 = s12 * s02 - s01 * s22
        c2 = s01 * s12 - s11 * s02
        det = s00 * c0 + s01 * c1 + s02 * c2
        if det == 0.0 or not math.isfinite(det):
            return _FAILED
        m0 = (b0 * c0 + b1 * (s02 * s12 - s01 * s22) + b2 * (s01 * s12 - s02 * s11)) / det
        m1 = (b0 * c1 + b1 * (s00 * s22 - s02 * s02) + b2 * (s02 * s01 - s00 * s12)) / det
        m2 = (b0 * c2 + b1 * (s01 * s02 - s00 * s12) + b2 * (s00 * s11 - s01 * s01)) / det
        nm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
        if not math.isfinite(nm) or nm <= 1.0:
            return _FAILED
        cx, cy, cz, alpha = m0 / nm, m1 / nm, m2 / nm, math.acos(1.0 / nm)
        inside = math.cos(max(alpha - 1.5 / f, 0.0))
        changed = False
        for j in range(k):
            new = cx * rays[0, j] + cy * rays[1, j] + cz * rays[2, j] <= inside
            if new != keep[j]:
                keep[j] = new
                changed = True
        if not changed:
            break
    return True, cx, cy, cz, alpha, bool(keep.all())


@jit
def _ground_cone(x: float, y: float, cam_h: float, pitch: float, radius: float):
    """``(ok, cx, cy, cz, alpha)``: axis and half-angle of the cone of a ball resting on the
    ground, seen along image direction (x, y) (normalised: (u - cx) / f); not ok if that ray
    does not go down."""
    n = math.sqrt(x * x + y * y + 1.0)
    cx, cy, cz = x / n, y / n, 1.0 / n
    down = cy * math.cos(pitch) + cz * math.sin(pitch)  # -(c . up)
    if down <= 1e-6 or cam_h <= radius:
        return False, 0.0, 0.0, 0.0, 0.0
    dist = (cam_h - radius) / down
    if dist <= radius:
        return False, 0.0, 0.0, 0.0, 0.0
    return True, cx, cy, cz, math.asin(radius / dist)


@jit
def _residuals(rays, x, y, cam_h, pitch, radius, edge, out):
    """Each ray's angle from the ground cone's axis minus its half-angle (plus the edge
    offset) into ``out``; False if the cone does not exist there."""
    ok, cx, cy, cz, alpha = _ground_cone(x, y, cam_h, pitch, radius)
    if not ok:
        return False
    for j in range(rays.shape[1]):
        d = cx * rays[0, j] + cy * rays[1, j] + cz * rays[2, j]
        out[j] = math.acos(min(max(d, -1.0), 1.0)) + edge - alpha
    return True


@jit
def fit_ground(rays: np.ndarray, x: float, y: float, f: float, cam_h: float, pitch: float,
               radius: float, edge: float):
    """Only the direction of a ball known to rest on the ground (2 unknowns: the image
    direction (x, y) of its axis, Gauss-Newton from the given one, numeric Jacobian, at most
    8 steps, until a step is under 0.01 px): robust where the border or the robot's own
    bumper leaves a short arc. Points more than 1.5 px inside the cone (cut by an occluder)
    are left out of each step.

    Args:
        cam_h, pitch, radius: camera height (m), pitch (rad), ball radius (m).
        edge: the outline points' offset from the true edge (rad).

    Returns:
        ``(ok, cx, cy, cz, alpha, True)``: whether the fit succeeded, the unit axis, the
        half-angle (rad) (the last field matches :func:`fit_cone`'s).
    """
    k = rays.shape[1]
    r0, rx, ry = np.empty(k), np.empty(k), np.empty(k)
    h = 1e-5
    cut = -1.5 / f
    for _ in range(8):
        if not (_residuals(rays, x, y, cam_h, pitch, radius, edge, r0)
                and _residuals(rays, x + h, y, cam_h, pitch, radius, edge, rx)
                and _residuals(rays, x, y + h, cam_h, pitch, radius, edge, ry)):
            return _FAILED
        n = 0
        axx = axy = ayy = gx = gy = 0.0
        for j in range(k):
            if r0[j] >= cut:
                n += 1
                jx, jy = (rx[j] - r0[j]) / h, (ry[j] - r0[j]) / h
                axx += jx * jx
                axy += jx * jy
                ayy += jy * jy
                gx += jx * r0[j]
                gy += jy * r0[j]
        if n < 4:
            return _FAILED
        # least squares by the 2x2 normal equations; where they are singular (rank 1), the
        # minimum-norm step: -A g / trace(A)^2 (A = J'J has one non-zero eigenvalue)
        det = axx * ayy - axy * axy
        if det > 1e-12 * max(axx * ayy, 1e-300):
            sx, sy = (-gx * ayy + gy * axy) / det, (-gy * axx + gx * axy) / det
        else:
            tr = axx + ayy
            if tr <= 0.0:
                sx = sy = 0.0
            else:
                sx, sy = -(axx * gx + axy * gy) / (tr * tr), -(axy * gx + ayy * gy) / (tr * tr)
        x, y = x + sx, y + sy
        if math.hypot(sx, sy) * f < 0.01:
            break
    ok, cx, cy, cz, alpha = _ground_cone(x, y, cam_h, pitch, radius)
    if not ok:
        return _FAILED
    return True, cx, cy, cz, alpha, True


def _compile() -> None:
    """Compile (or load from numba's disk cache) both fits now, on a synthetic arc, so that
    the control loop's first frame with a ball does not pay for it (~0.4 s)."""
    t = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    rays = np.stack([0.05 * np.cos(t), 0.05 * np.sin(t), np.ones_like(t)])
    rays /= np.sqrt((rays * rays).sum(axis=0))
    for r in (rays, np.asfortranarray(rays)):  # a boolean column selection is F-ordered
        fit_cone(r, 277.0)
        fit_ground(r, 0.0, 0.0, 277.0, 0.3, 0.3, 0.1, 0.5 / 277.0)


_compile()
