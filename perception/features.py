"""Image features from one RGB frame: ball (4), goal (11), other robot (5).

Layout, normalisation and the out-of-view rule are the ones of ``sim/projection.py`` (the
analytic ground truth the fast simulator trains on); this package may not import ``sim``, so
the constants are repeated here and a test asserts they agree:

    * ``x = (u - W/2) / (W/2)``, ``y = (v - H/2) / (H/2)`` (image spans [-1, 1]^2, u right,
      v down); areas as fractions of ``W * H``; widths / W, heights / H.
    * ball ``area, x, y, radius``: the WHOLE silhouette ellipse of the sphere (also when the
      border or the keeper cuts it): area, centre, ``sqrt(a * b) / W``.
    * goal ``area, x, y, tl_x, tl_y, tr_x, tr_y, br_x, br_y, bl_x, bl_y``: the mouth
      quadrilateral clipped to the image; corners are that polygon's extreme vertices towards
      the four image diagonals (top-left = argmin(x + y), top-right = argmax(x - y),
      bottom-right = argmax(x + y), bottom-left = argmin(x - y)).
    * robot ``area, x, y, width, height``: the keeper's silhouette clipped to the image, its
      centroid and bounding box.
    * Not visible: the all-zero vector (``area == 0``), and the ``*_visible`` flag false.
      Ball visible: the fitted ellipse centre lies in the image and is not covered by the
      keeper (keeper-coloured pixels there: the ball is behind it). Goal / robot visible: area
      ``>= MIN_AREA_FRAC``.

Method (one HSV conversion, one ``inRange`` per object):
    * Ball: the largest orange blob after a 3x3 opening (removes noise specks and blur
      fringes). Its outline points, except those on the image border, are turned into
      viewing rays and the sphere's silhouette cone is fitted linearly (``ray . m = 1``,
      ``cos(alpha) = 1/|m|``); points well inside the fitted cone (cut by an occluder) are
      dropped and the cone refitted.
      Outline points next to keeper pixels are left out (the keeper may hide the ball there)
      unless they are most of the outline (the ball is in front of the keeper). When the
      outline is cut (border, keeper, the robot's own bumper at the image bottom),
      only the direction is fitted, for a ball resting on the ground (the calibration's camera
      height and pitch give its distance, hence its size): a short arc then still gives the
      true centre and size.
    * Goal and robot: mask eroded by 3x3 (removes one- and two-pixel fringes from blur and
      noise), the convex hull of all remaining blobs (so the keeper in front of the goal, or
      the ball in front of the keeper, does not dent it), offset back out by the erosion. For
      the goal the hull is simplified to its few long edges and short edges cut off by an
      occluder at a corner are removed by extending their neighbours (the goal's corner
      hidden by the keeper is recovered). Where the ball and the keeper hide the whole bottom
      edge, a bottom corner is placed below its top corner from the camera's height and
      pitch and the mouth's height (calibration ``goal_height_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from perception.calibration import Calibration, default_calibration

FEATURE_SIZES = {"ball": 4, "goal": 11, "robot": 5}
BALL_FIELDS = ("area", "x", "y", "radius")
GOAL_FIELDS = ("area", "x", "y", "tl_x", "tl_y", "tr_x", "tr_y", "br_x", "br_y", "bl_x", "bl_y")
ROBOT_FIELDS = ("area", "x", "y", "width", "height")
#: Goal and robot count as visible from this fraction of the image area on (20 px at 320x240).
MIN_AREA_FRAC = 20.0 / (320 * 240)

_MIN_BALL_PIXELS = 6
_KERNEL = np.ones((3, 3), np.uint8)
_KERNEL5 = np.ones((5, 5), np.uint8)
#: Offset from the hull of pixel centres to the true outline (px), before erosion's own offset.
_EDGE_OFFSET_PX = 0.5
#: The edge offset of the ball's outline points (px): they are the outermost pixel centres.
_BALL_EDGE_PX = 0.5


@dataclass(frozen=True, slots=True)
class Features:
    """The three feature vectors of one frame (layout: module docstring)."""

    ball: np.ndarray
    goal: np.ndarray
    robot: np.ndarray
    ball_visible: bool
    goal_visible: bool
    robot_visible: bool

    def vector(self) -> np.ndarray:
        """All 20 features: ball[0:4], goal[4:15], robot[15:20]."""
        return np.concatenate([self.ball, self.goal, self.robot])


def _check_image(image) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image must be a numpy array (H, W, 3) uint8 RGB, got "
                         f"{type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image must have dtype uint8 (0..255 RGB), got {image.dtype}; "
                         "convert with (img * 255).astype(np.uint8) or img.astype(np.uint8)")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3) RGB, got shape {image.shape}; drop an "
                         "alpha channel with img[..., :3], stack a grey image to 3 channels")
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise ValueError(f"image must be at least 8x8 pixels, got {image.shape[1]}x"
                         f"{image.shape[0]} (empty frame?)")
    return np.ascontiguousarray(image)


def _mask(hsv: np.ndarray, cal: Calibration, name: str) -> np.ndarray:
    bounds = cal.bounds(name)
    m = cv2.inRange(hsv, *bounds[0])
    for lo, hi in bounds[1:]:
        m |= cv2.inRange(hsv, lo, hi)
    return m


# --- ball ---------------------------------------------------------------------------------
def _ellipse_from_cone(c: np.ndarray, sin_a: float, f: float, w: int, h: int):
    """Silhouette ellipse of a sphere seen along unit direction ``c`` with half-angle alpha:
    centre (u, v) px, semi-axes (a, b) px; None if it is not a bounded ellipse."""
    cos_a = math.sqrt(max(0.0, 1.0 - sin_a * sin_a))
    cos_t = float(c[2])
    rho = math.hypot(c[0], c[1])
    denom = cos_t * cos_t - sin_a * sin_a
    if cos_t <= 0 or denom <= 1e-6:
        return None
    r0 = rho * cos_t / denom
    ex, ey = (c[0] / rho, c[1] / rho) if rho > 1e-12 else (1.0, 0.0)
    a = sin_a * cos_a / denom * f
    b = sin_a / math.sqrt(denom) * f
    return w / 2 + f * r0 * ex, h / 2 + f * r0 * ey, a, b


def _fit_cone(rays: np.ndarray, f: float):
    """Fit a sphere's silhouette cone to outline rays (K, 3), unit vectors in the camera
    frame (linear, 3 unknowns).

    Returns:
        ``(c, alpha, all_used)``: unit axis, half-angle (rad), whether no point was dropped
        as cut by an occluder; None if the fit fails.
    """
    keep = np.ones(len(rays), bool)
    c, alpha = None, 0.0
    for _ in range(3):
        if keep.sum() < 5:
            return None
        rk = rays[keep]
        try:  # normal equations of rays . m = 1 (3x3; well conditioned for a visible arc)
            m = np.linalg.solve(rk.T @ rk, rk.sum(axis=0))
        except np.linalg.LinAlgError:
            return None
        nm = math.sqrt(float(m @ m))
        if not np.isfinite(nm) or nm <= 1.0:
            return None
        c, alpha = m / nm, math.acos(1.0 / nm)
        # Points well inside the cone (angle < alpha - 1.5 px) were cut by an occluder.
        new = rays @ c <= math.cos(max(alpha - 1.5 / f, 0.0))
        if np.array_equal(new, keep):
            break
        keep = new
    return c, alpha, bool(keep.all())


def _ground_cone(x: float, y: float, ground: tuple[float, float, float]):
    """Axis and half-angle of the cone of a ball resting on the ground, seen along image
    direction (x, y) (normalised: (u - cx) / f); None if that ray does not go down."""
    cam_h, pitch, radius = ground
    c = np.array([x, y, 1.0])
    c /= np.linalg.norm(c)
    down = c[1] * math.cos(pitch) + c[2] * math.sin(pitch)  # -(c . up)
    if down <= 1e-6 or cam_h <= radius:
        return None
    dist = (cam_h - radius) / down
    if dist <= radius:
        return None
    return c, math.asin(radius / dist)


def _fit_ground(rays: np.ndarray, c0: np.ndarray, f: float, ground):
    """Fit only the direction of a ball known to rest on the ground (2 unknowns, Gauss-Newton
    from ``c0``): robust where the border or the robot's own bumper leaves a short arc."""
    p = np.array([c0[0] / c0[2], c0[1] / c0[2]]) if c0[2] > 1e-6 else None
    if p is None:
        return None
    edge = _BALL_EDGE_PX / f

    def resid(q, keep):
        cone = _ground_cone(q[0], q[1], ground)
        if cone is None:
            return None
        ang = np.arccos(np.clip(rays @ cone[0], -1.0, 1.0))
        return ang + edge - cone[1]

    keep = np.ones(len(rays), bool)
    for _ in range(8):
        r0 = resid(p, keep)
        if r0 is None:
            return None
        keep = r0 >= -1.5 / f  # drop points cut by an occluder
        if keep.sum() < 4:
            return None
        jac = np.empty((int(keep.sum()), 2))
        for j in range(2):
            dq = np.zeros(2)
            dq[j] = 1e-5
            rj = resid(p + dq, keep)
            if rj is None:
                return None
            jac[:, j] = (rj[keep] - r0[keep]) / 1e-5
        step, *_ = np.linalg.lstsq(jac, -r0[keep], rcond=None)
        p = p + step
        if np.hypot(*step) * f < 0.01:
            break
    cone = _ground_cone(p[0], p[1], ground)
    return None if cone is None else (cone[0], cone[1])


def _ball(mask: np.ndarray, robot_mask: np.ndarray, f: float, ground) -> np.ndarray | None:
    h, w = mask.shape
    # Opening (3x3) removes noise specks and the one- or two-pixel colour fringes that blur
    # puts along other objects' edges (magenta next to yellow blends into orange).
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _KERNEL)
    contours, _ = cv2.findContours(opened, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    best = max(contours, key=cv2.contourArea)
    if len(best) < _MIN_BALL_PIXELS:
        return None
    every = best[:, 0, :].astype(float) + 0.5
    on_border = ((every[:, 0] <= 0.5) | (every[:, 0] >= w - 0.5) | (every[:, 1] <= 0.5) |
                 (every[:, 1] >= h - 0.5))
    if np.count_nonzero(~on_border) < 5:
        return None
    rays = np.column_stack([(every - [w / 2, h / 2]) / f, np.ones(len(every))])
    rays /= np.sqrt(np.einsum("ij,ij->i", rays, rays))[:, None]
    # Outline points next to the keeper may be where the keeper hides the ball (a cap above
    # the keeper also fits a small, far circle): leave them out unless they are most of the
    # outline (then the ball is in front of the keeper and they are its true edge).
    use = ~on_border
    x0, y0, bw, bh = cv2.boundingRect(best)
    x0, y0, x1, y1 = max(x0 - 3, 0), max(y0 - 3, 0), min(x0 + bw + 3, w), min(y0 + bh + 3, h)
    near = robot_mask[y0:y1, x0:x1]
    touching = bool(near.any())
    if touching:
        near = cv2.dilate(near, _KERNEL5)
        ij = best[:, 0, :]
        adj = near[ij[:, 1] - y0, ij[:, 0] - x0] > 0
        if np.count_nonzero(use & ~adj) >= max(5, 0.4 * np.count_nonzero(use)):
            use &= ~adj
        else:
            touching = False
    fit = _fit_cone(rays[use], f)
    if fit is not None and fit[2] and not on_border.any() and not touching:
        c, alpha = fit[0], fit[1] + _BALL_EDGE_PX / f  # whole outline seen: free fit
    else:
        # Cut by the border or an occluder: fit the direction of a ball on the ground.
        if fit is not None:
            c0 = fit[0]
        else:
            m = every.mean(axis=0)
            c0 = np.array([(m[0] - w / 2) / f, (m[1] - h / 2) / f, 1.0])
        fit = _fit_ground(rays[use], c0, f, ground)
        if fit is None:
            return None
        c, alpha = fit
    # The fitted silhouette must contain the whole blob (else the fit is degenerate).
    ang = np.arccos(np.clip(rays @ c, -1.0, 1.0))
    if np.sort(ang)[int(0.95 * (len(ang) - 1))] > alpha + 2.0 / f:
        return None
    ell = _ellipse_from_cone(c, math.sin(alpha), f, w, h)
    if ell is None:
        return None
    u, v, a, b = ell
    if not (0 <= u <= w and 0 <= v <= h) or not np.isfinite([u, v, a, b]).all():
        return None
    # The projection's rule: a ball whose centre is behind the keeper is not visible.
    iu, iv = min(int(u), w - 1), min(int(v), h - 1)
    win = (slice(max(iv - 1, 0), iv + 2), slice(max(iu - 1, 0), iu + 2))
    if np.count_nonzero(robot_mask[win]) > np.count_nonzero(mask[win]):
        return None
    blob = cv2.contourArea(best) + 0.5 * len(best)  # ~ pixel count
    if math.pi * a * b < 0.7 * blob:
        return None  # a degenerate fit: the cone misses the blob
    if on_border.any() and blob < 0.15 * math.pi * a * b:
        return None  # a sliver at the border: too little of the outline to place the ball
    return np.array([math.pi * a * b / (w * h), (u - w / 2) / (w / 2), (v - h / 2) / (h / 2),
                     math.sqrt(a * b) / w])


# --- polygons (goal, robot) ------------------------------------------------------------------
def _hull(mask: np.ndarray) -> np.ndarray | None:
    """Convex hull (K, 2) px (pixel-centre coordinates) of the eroded mask's blobs."""
    er = cv2.erode(mask, _KERNEL)
    contours, _ = cv2.findContours(er, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    if len(contours) > 1:
        # Pieces split by an occluder are kept; specks (JPEG and blur colour fringes that
        # survive the erosion, mostly at the border) are not.
        areas = [cv2.contourArea(c) + len(c) for c in contours]
        keep = min(max(4.0, 0.03 * max(areas)), max(areas))  # the largest always stays
        pts = np.concatenate([c for c, a in zip(contours, areas) if a >= keep])
    else:
        pts = contours[0]
    hull = cv2.convexHull(pts)
    if len(hull) >= 3:
        hull = cv2.approxPolyDP(hull, 0.7, True)
    if len(hull) < 3:
        return None
    return hull[:, 0, :].astype(float) + 0.5


def _next(a: np.ndarray) -> np.ndarray:
    """The next vertex of each vertex of a closed polygon (cheaper than np.roll)."""
    return np.concatenate([a[1:], a[:1]])


def _prev(a: np.ndarray) -> np.ndarray:
    return np.concatenate([a[-1:], a[:-1]])


def _area2(p: np.ndarray) -> float:
    """Twice the signed area of polygon (K, 2)."""
    x, y = p[:, 0], p[:, 1]
    q = _next(p)
    return float(np.dot(x, q[:, 1]) - np.dot(q[:, 0], y))


def _line_cross(p0, d0, p1, d1):
    """Intersection of lines p0 + s d0 and p1 + t d1; (point, s, t) or None if parallel."""
    den = d0[0] * d1[1] - d0[1] * d1[0]
    if abs(den) < 1e-12:
        return None
    q = p1 - p0
    s = (q[0] * d1[1] - q[1] * d1[0]) / den
    t = (q[0] * d0[1] - q[1] * d0[0]) / den
    return p0 + s * d0, s, t


def _occluded_edge(a, b, sign: float, occluder: np.ndarray) -> bool:
    """Whether the pixels just outside edge a->b belong to an occluder (2 of 3 samples)."""
    h, w = occluder.shape
    d = b - a
    ln = math.hypot(d[0], d[1])
    if ln < 1e-9:
        return False
    out = sign * np.array([d[1], -d[0]]) / ln  # outward normal
    hits = 0
    for t in (0.25, 0.5, 0.75):
        q = a + t * d + 3.0 * out
        iu, iv = int(q[0]), int(q[1])
        hits += 0 <= iu < w and 0 <= iv < h and occluder[iv, iu] > 0
    return hits >= 2


def _hidden(x: np.ndarray, occluder: np.ndarray) -> bool:
    """Whether point x (px) is covered by the occluder (a recovered corner must be)."""
    h, w = occluder.shape
    iu, iv = int(min(max(x[0], 0), w - 1)), int(min(max(x[1], 0), h - 1))
    return bool(occluder[max(iv - 2, 0):iv + 3, max(iu - 2, 0):iu + 3].any())


def _cut_corners(poly: np.ndarray, w: int, h: int, occluder: np.ndarray,
                 max_frac: float = 0.15) -> np.ndarray:
    """Simplify a hull towards four vertices by removing edges and extending their
    neighbours to meet: tiny edges (rasterisation steps, < 2 px^2 added) and edges along an
    occluder whose neighbours meet behind it (the keeper or ball hides a corner; up to
    ``max_frac`` more area). Edges on the image border and edges with background outside
    them stay."""
    total = abs(_area2(poly)) / 2
    sign = 1.0 if _area2(poly) > 0 else -1.0
    while len(poly) > 4:
        k = len(poly)
        best, best_cost = None, math.inf
        for i in range(k):
            a, b = poly[i], poly[(i + 1) % k]
            if _on_same_border(a, b, w, h):
                continue
            pa, pb = poly[i - 1], poly[(i + 2) % k]
            hit = _line_cross(pa, a - pa, pb, b - pb)
            if hit is None or hit[1] < 1.0 or hit[2] < 1.0:
                continue  # the neighbours do not meet beyond this edge
            x = hit[0]
            if not (-1.0 <= x[0] <= w + 1.0 and -1.0 <= x[1] <= h + 1.0):
                continue  # a corner outside the image would be a border edge instead
            cost = abs((b[0] - a[0]) * (x[1] - a[1]) - (b[1] - a[1]) * (x[0] - a[0])) / 2
            if cost >= best_cost:
                continue
            if cost < 2.0 or (cost < max_frac * total and _occluded_edge(a, b, sign, occluder)
                              and _hidden(x, occluder)):
                best, best_cost = (i, x), cost
        if best is None:
            break
        i, x = best
        poly = np.vstack([poly[: i], x[None], poly[i + 2:]]) if i + 1 < k else \
            np.vstack([x[None], poly[1: i]])
    return poly


def _on_same_border(a, b, w, h, tol: float = 2.01) -> bool:
    return bool((a[0] <= tol and b[0] <= tol) or (a[0] >= w - tol and b[0] >= w - tol) or
                (a[1] <= tol and b[1] <= tol) or (a[1] >= h - tol and b[1] >= h - tol))


def _offset(poly: np.ndarray) -> np.ndarray:
    """Push every edge of a convex polygon out by the pixel-centre and 3x3-erosion offsets."""
    if _area2(poly) < 0:
        poly = poly[::-1]
    d = _next(poly) - poly
    ln = np.linalg.norm(d, axis=1)
    ok = ln > 1e-9
    poly, d, ln = poly[ok], d[ok], ln[ok]
    nrm = np.column_stack([d[:, 1], -d[:, 0]]) / ln[:, None]  # outward for counter-clockwise
    dist = _EDGE_OFFSET_PX + np.abs(nrm).sum(axis=1)  # the 3x3 square's support function
    # Offset lines n . x = n . p + dist; vertex i is where lines i-1 and i meet.
    c = np.einsum("ij,ij->i", nrm, poly) + dist
    n0, c0 = _prev(nrm), _prev(c)
    det = n0[:, 0] * nrm[:, 1] - n0[:, 1] * nrm[:, 0]
    good = np.abs(det) > 1e-6
    safe = np.where(good, det, 1.0)
    x = (c0 * nrm[:, 1] - c * n0[:, 1]) / safe
    y = (n0[:, 0] * c - nrm[:, 0] * c0) / safe
    fallback = poly + nrm * dist[:, None]
    return np.where(good[:, None], np.column_stack([x, y]), fallback)


def _area_centroid(p: np.ndarray) -> tuple[float, np.ndarray]:
    x, y = p[:, 0], p[:, 1]
    q = _next(p)
    xn, yn = q[:, 0], q[:, 1]
    cr = x * yn - xn * y
    a = cr.sum() / 2
    if abs(a) < 1e-12:
        return 0.0, p.mean(axis=0)
    return abs(a), np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * a)


def _below(top, w: int, h: int, f: float, mouth) -> np.ndarray | None:
    """The image point (px) of the mouth's bottom corner under its top corner ``top``: the
    top corner's ray meets the plane at the mouth's height, the bottom corner lies on the
    ground below that point. ``mouth = (camera height, pitch, mouth height)``; None where the
    ray does not reach that plane in front of the camera."""
    cam_h, pitch, mouth_h = mouth
    xt, yt = (top[0] - w / 2) / f, (top[1] - h / 2) / f
    up = -(yt * math.cos(pitch) + math.sin(pitch))  # the ray's upward part (forward = 1)
    if abs(up) < 1e-6:
        return None
    s = (mouth_h - cam_h) / up
    if s <= 0:
        return None
    fwd, right = s * (math.cos(pitch) - yt * math.sin(pitch)), s * xt
    z = fwd * math.cos(pitch) + cam_h * math.sin(pitch)  # the ground point in camera axes
    y = -fwd * math.sin(pitch) + cam_h * math.cos(pitch)
    if z <= 1e-6:
        return None
    return np.array([w / 2 + f * right / z, h / 2 + f * y / z])


def _recover_bottom(poly: np.ndarray, w: int, h: int, occluder: np.ndarray, f: float,
                    mouth) -> np.ndarray:
    """The mouth polygon with the bottom corners the ball or the keeper hides put back.

    Where the ball and the keeper hide the whole bottom edge, the posts do not meet below
    them, so :func:`_cut_corners` cannot extend them: each top corner (off the image border)
    gives its bottom corner by :func:`_below`, which is added if it lies in the image and
    under occluder pixels. Measured on 1,101 closed-loop frames in the
    pybullet pocket world: the goal's discrete state disagreed with the analytic features'
    in 28.1 % of the frames without this, 6.5 % with it."""
    s, t = poly[:, 0] + poly[:, 1], poly[:, 0] - poly[:, 1]
    extra = []
    for top in (poly[s.argmin()].tolist(), poly[t.argmax()].tolist()):
        if min(top[0], top[1], w - top[0], h - top[1]) <= 2.01:
            continue  # a corner cut by the border is not the mouth's corner
        b = _below(top, w, h, f, mouth)
        # (one inside the polygon would leave the hull as it is)
        if b is not None and 0.0 <= b[0] <= w and 0.0 <= b[1] <= h and _hidden(b, occluder):
            extra.append(b)
    if not extra:
        return poly
    pts = np.vstack([poly, *extra]).astype(np.float32)
    return cv2.convexHull(pts).reshape(-1, 2).astype(float)


def _polygon(mask: np.ndarray, occluder: np.ndarray | None = None, f: float = 0.0,
             mouth=None) -> np.ndarray | None:
    """Features of one object's mask; the goal's (``occluder`` given) with the corners the
    occluder hides recovered (``mouth``: see :func:`_below`; ``f``: focal length, px)."""
    h, w = mask.shape
    hull = _hull(mask)
    if hull is None:
        return None
    goal = occluder is not None
    if goal:
        hull = _cut_corners(hull, w, h, occluder)
    poly = _offset(hull)
    if goal and mouth is not None:
        poly = _recover_bottom(poly, w, h, occluder, f, mouth)
    poly[:, 0] = np.clip(poly[:, 0], 0.0, w)
    poly[:, 1] = np.clip(poly[:, 1], 0.0, h)
    area, cen = _area_centroid(poly)
    if area < MIN_AREA_FRAC * w * h or not np.isfinite(poly).all():
        return None
    half = np.array([w / 2, h / 2])
    xy = (poly - half) / half
    head = [area / (w * h), *((cen - half) / half)]
    if goal:
        s, t = xy[:, 0] + xy[:, 1], xy[:, 0] - xy[:, 1]
        picks = (np.argmin(s), np.argmax(t), np.argmax(s), np.argmin(t))
        return np.array(head + [v for k in picks for v in xy[k]])
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    return np.array(head + [(hi[0] - lo[0]) / w, (hi[1] - lo[1]) / h])


def extract_features(image: np.ndarray, calibration: Calibration | None = None) -> Features:
    """Features of one frame.

    Args:
        image: RGB frame, (H, W, 3) uint8, at least 8x8.
        calibration: colour thresholds and field of view; the simulator's defaults if None.

    Returns:
        :class:`Features` (layout and rules: module docstring); never NaN.

    Raises:
        ValueError: the image is not (H, W, 3) uint8 or is smaller than 8x8.
    """
    img = _check_image(image)
    cal = calibration or default_calibration()
    h, w = img.shape[:2]
    f = (w / 2) / math.tan(cal.hfov_rad / 2)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    robot_mask = _mask(hsv, cal, "robot")
    ball_mask = _mask(hsv, cal, "ball")
    ground = (cal.camera_height_m, math.radians(cal.camera_pitch_deg), cal.ball_radius_m)
    ball = _ball(ball_mask, robot_mask, f, ground)
    # Orange blended with the green field has the goal's hue: the ring that blur and JPEG
    # leave around the ball is not goal (the hull bridges the gap where the ball hides it).
    goal_mask = cv2.subtract(_mask(hsv, cal, "goal"), cv2.dilate(ball_mask, _KERNEL5))
    mouth = (cal.camera_height_m, math.radians(cal.camera_pitch_deg), cal.goal_height_m)
    goal = _polygon(goal_mask, occluder=robot_mask | ball_mask, f=f, mouth=mouth)
    robot = _polygon(robot_mask)
    return Features(
        ball=ball if ball is not None else np.zeros(FEATURE_SIZES["ball"]),
        goal=goal if goal is not None else np.zeros(FEATURE_SIZES["goal"]),
        robot=robot if robot is not None else np.zeros(FEATURE_SIZES["robot"]),
        ball_visible=ball is not None, goal_visible=goal is not None,
        robot_visible=robot is not None)
