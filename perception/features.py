"""Image features from one RGB frame: ball (4), goal (11), keeper (5).

Layout, normalisation and the out-of-view rule are :mod:`spec.features` (the same the
analytic projection of the simulators computes). What perception adds:

    * Not visible: the all-zero vector (``area == 0``), and the ``*_visible`` flag false.
      Ball visible: the fitted ellipse centre lies in the image and is not covered by the
      keeper (keeper-coloured pixels there: the ball is behind it). Goal / keeper visible:
      area ``>= MIN_AREA_FRAC``.
    * :class:`Features` names the keeper's block ``robot``, as the colour calibration names
      its colour class (the keeper is the other robot on the field).

Method (one HSV conversion; per object one threshold of each HSV plane):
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
      true centre and size. Both fits are compiled kernels (:mod:`perception.ball_fit`).
    * Goal and robot: mask eroded by 3x3 (removes one- and two-pixel fringes from blur and
      noise), the convex hull of all remaining blobs (so the keeper in front of the goal, or
      the ball in front of the keeper, does not dent it), offset back out by the erosion. For
      the goal the hull is simplified to its few long edges and short edges cut off by an
      occluder at a corner are removed by extending their neighbours (the goal's corner
      hidden by the keeper is recovered). Where the ball and the keeper hide the whole bottom
      edge, a bottom corner is placed below its top corner from the camera's height and
      pitch and the mouth's height (calibration ``goal_height_m``).

Speed (budget 1 ms per 320x240 frame, one core): the masks are thresholded plane by plane,
morphology and contours run in each mask's bounding box (with a margin of empty pixels, so
the results are those of the whole frame), and the polygons are Python floats (on a dozen
vertices a numpy call costs more than its arithmetic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from perception.ball_fit import fit_cone, fit_ground
from perception.calibration import Calibration, default_calibration
from spec.features import FEATURE_SIZES, MIN_AREA_FRAC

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
        """All 20 features in :data:`spec.features.FEATURE_SLICES` order (the keeper last)."""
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


def _plane_mask(plane: np.ndarray, lo: int, hi: int, top: int) -> np.ndarray | None:
    """``lo <= plane <= hi`` as a 0/255 mask; None when every value (0..top) passes."""
    if lo <= 0 and hi >= top:
        return None
    if hi >= 255:
        return cv2.threshold(plane, lo - 1, 255, cv2.THRESH_BINARY)[1]
    return cv2.inRange(plane, lo, hi)


def _mask(planes: tuple[np.ndarray, np.ndarray, np.ndarray], cal: Calibration,
          name: str) -> np.ndarray:
    """The object's pixels (0/255, (H, W) uint8): the union of its HSV boxes, each the AND of
    one test per plane (the same pixels as ``cv2.inRange`` on the HSV image)."""
    hue, sat, val = planes
    out = None
    for r in getattr(cal, name):
        if r.h_lo <= r.h_hi:
            m = _plane_mask(hue, r.h_lo, r.h_hi, 179)
        else:  # wraps through red: not strictly between h_hi and h_lo
            m = cv2.bitwise_not(cv2.inRange(hue, r.h_hi + 1, r.h_lo - 1))
        for plane, lo, hi in ((sat, r.s_lo, r.s_hi), (val, r.v_lo, r.v_hi)):
            p = _plane_mask(plane, lo, hi, 255)
            if p is not None:
                m = p if m is None else cv2.bitwise_and(m, p)
        if m is None:
            m = np.full(hue.shape, 255, np.uint8)
        out = m if out is None else cv2.bitwise_or(out, m)
    return out


def _box(mask: np.ndarray, pad: int):
    """The bounding box of a mask's pixels grown by ``pad`` and clipped to the image,
    ``(x0, y0, x1, y1)`` (half-open), or None for an empty mask."""
    x, y, bw, bh = cv2.boundingRect(mask)
    if bw == 0:
        return None
    h, w = mask.shape
    return max(x - pad, 0), max(y - pad, 0), min(x + bw + pad, w), min(y + bh + pad, h)


# --- ball ---------------------------------------------------------------------------------
def _ellipse_from_cone(c, sin_a: float, f: float, w: int, h: int):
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


def _ball(mask: np.ndarray, robot_mask: np.ndarray, f: float, ground) -> np.ndarray | None:
    h, w = mask.shape
    box = _box(mask, 2)
    if box is None:
        return None
    bx0, by0, bx1, by1 = box
    # Opening (3x3) removes noise specks and the one- or two-pixel colour fringes that blur
    # puts along other objects' edges (magenta next to yellow blends into orange).
    opened = cv2.morphologyEx(mask[by0:by1, bx0:bx1], cv2.MORPH_OPEN, _KERNEL)
    contours, _ = cv2.findContours(opened, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE,
                                   offset=(bx0, by0))
    if not contours:
        return None
    best = max(contours, key=cv2.contourArea)
    if len(best) < _MIN_BALL_PIXELS:
        return None
    ij = best[:, 0, :]
    x0, y0, bw, bh = cv2.boundingRect(best)
    cut = x0 == 0 or y0 == 0 or x0 + bw == w or y0 + bh == h
    if cut:  # the outermost pixel centres on the image border
        on_border = (ij[:, 0] == 0) | (ij[:, 0] == w - 1) | (ij[:, 1] == 0) | (ij[:, 1] == h - 1)
        use = ~on_border
        if np.count_nonzero(use) < 5:
            return None
    else:
        use = None  # every point
    rays = np.empty((3, len(ij)))  # unit viewing rays of the outermost pixel centres
    rays[:2] = ij.T
    rays[0] += 0.5 - w / 2
    rays[1] += 0.5 - h / 2
    rays[:2] /= f
    rays[2] = 1.0
    rays /= np.sqrt(rays[0] * rays[0] + rays[1] * rays[1] + 1.0)
    # Outline points next to the keeper may be where the keeper hides the ball (a cap above
    # the keeper also fits a small, far circle): leave them out unless they are most of the
    # outline (then the ball is in front of the keeper and they are its true edge).
    x0, y0, x1, y1 = max(x0 - 3, 0), max(y0 - 3, 0), min(x0 + bw + 3, w), min(y0 + bh + 3, h)
    near = robot_mask[y0:y1, x0:x1]
    touching = cv2.countNonZero(near) > 0
    if touching:
        near = cv2.dilate(near, _KERNEL5)
        adj = near[ij[:, 1] - y0, ij[:, 0] - x0] > 0
        free = ~adj if use is None else use & ~adj
        n_use = len(ij) if use is None else np.count_nonzero(use)
        if np.count_nonzero(free) >= max(5, 0.4 * n_use):
            use = free
        else:
            touching = False
    ray_use = rays if use is None else rays[:, use]
    ok, cx, cy, cz, alpha, all_used = fit_cone(ray_use, f)
    if ok and all_used and not cut and not touching:
        alpha += _BALL_EDGE_PX / f  # whole outline seen: free fit
    else:
        # Cut by the border or an occluder: fit the direction of a ball on the ground.
        if not ok:  # from the blob's mean direction
            m = (ij + 0.5).mean(axis=0)
            x, y = (m[0] - w / 2) / f, (m[1] - h / 2) / f
        elif cz > 1e-6:  # from the free fit's axis
            x, y = cx / cz, cy / cz
        else:
            return None
        ok, cx, cy, cz, alpha, _ = fit_ground(ray_use, float(x), float(y), f, *ground,
                                              _BALL_EDGE_PX / f)
        if not ok:
            return None
    c = np.array([cx, cy, cz])
    # The fitted silhouette must contain the whole blob (else the fit is degenerate): the
    # 95th percentile of the outline's angles from the axis is within 2 px of the cone's.
    dots = c @ rays
    k = len(ij) - 1 - int(0.95 * (len(ij) - 1))
    if np.partition(dots, k)[k] < math.cos(alpha + 2.0 / f):
        return None
    ell = _ellipse_from_cone((cx, cy, cz), math.sin(alpha), f, w, h)
    if ell is None:
        return None
    u, v, a, b = ell
    if not (0 <= u <= w and 0 <= v <= h) or not all(map(math.isfinite, ell)):
        return None
    # The projection's rule: a ball whose centre is behind the keeper is not visible.
    iu, iv = min(int(u), w - 1), min(int(v), h - 1)
    win = (slice(max(iv - 1, 0), iv + 2), slice(max(iu - 1, 0), iu + 2))
    if cv2.countNonZero(robot_mask[win]) > cv2.countNonZero(mask[win]):
        return None
    blob = cv2.contourArea(best) + 0.5 * len(best)  # ~ pixel count
    if math.pi * a * b < 0.7 * blob:
        return None  # a degenerate fit: the cone misses the blob
    if cut and blob < 0.15 * math.pi * a * b:
        return None  # a sliver at the border: too little of the outline to place the ball
    return np.array([math.pi * a * b / (w * h), (u - w / 2) / (w / 2), (v - h / 2) / (h / 2),
                     math.sqrt(a * b) / w])


# --- polygons (goal, robot): lists of (x, y) px ----------------------------------------------
def _hull(mask: np.ndarray, ox: int, oy: int) -> list | None:
    """Convex hull (pixel-centre coordinates) of the eroded mask's blobs; ``mask`` is a box
    of the frame with one empty pixel of margin, whose corner is at ``(ox, oy)``."""
    er = cv2.erode(mask, _KERNEL)
    contours, _ = cv2.findContours(er, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE,
                                   offset=(ox, oy))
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
    return [(x + 0.5, y + 0.5) for x, y in hull[:, 0, :].tolist()]


def _area2(p: list) -> float:
    """Twice the signed area of a polygon."""
    q = p[1:] + p[:1]
    return (sum(a[0] * b[1] for a, b in zip(p, q)) - sum(b[0] * a[1] for a, b in zip(p, q)))


def _line_cross(p0, d0, p1, d1):
    """Intersection of lines p0 + s d0 and p1 + t d1; (point, s, t) or None if parallel."""
    den = d0[0] * d1[1] - d0[1] * d1[0]
    if abs(den) < 1e-12:
        return None
    qx, qy = p1[0] - p0[0], p1[1] - p0[1]
    s = (qx * d1[1] - qy * d1[0]) / den
    t = (qx * d0[1] - qy * d0[0]) / den
    return (p0[0] + s * d0[0], p0[1] + s * d0[1]), s, t


def _occluded_edge(a, b, sign: float, occluder: np.ndarray) -> bool:
    """Whether the pixels just outside edge a->b belong to an occluder (2 of 3 samples)."""
    h, w = occluder.shape
    dx, dy = b[0] - a[0], b[1] - a[1]
    ln = math.hypot(dx, dy)
    if ln < 1e-9:
        return False
    ox, oy = sign * dy / ln * 3.0, -sign * dx / ln * 3.0  # outward normal, 3 px
    hits = 0
    for t in (0.25, 0.5, 0.75):
        iu, iv = int(a[0] + t * dx + ox), int(a[1] + t * dy + oy)
        hits += 0 <= iu < w and 0 <= iv < h and occluder.item(iv, iu) > 0
    return hits >= 2


def _hidden(x, occluder: np.ndarray) -> bool:
    """Whether point x (px) is covered by the occluder (a recovered corner must be)."""
    h, w = occluder.shape
    iu, iv = int(min(max(x[0], 0), w - 1)), int(min(max(x[1], 0), h - 1))
    return cv2.countNonZero(occluder[max(iv - 2, 0):iv + 3, max(iu - 2, 0):iu + 3]) > 0


def _cut_corners(poly: list, w: int, h: int, occluder: np.ndarray,
                 max_frac: float = 0.15) -> list:
    """Simplify a hull towards four vertices by removing edges and extending their
    neighbours to meet: tiny edges (rasterisation steps, < 2 px^2 added) and edges along an
    occluder whose neighbours meet behind it (the keeper or ball hides a corner; up to
    ``max_frac`` more area). Edges on the image border and edges with background outside
    them stay."""
    area2 = _area2(poly)
    total = abs(area2) / 2
    sign = 1.0 if area2 > 0 else -1.0
    while len(poly) > 4:
        k = len(poly)
        best, best_cost = None, math.inf
        for i in range(k):
            a, b = poly[i], poly[(i + 1) % k]
            if _on_same_border(a, b, w, h):
                continue
            pa, pb = poly[i - 1], poly[(i + 2) % k]
            hit = _line_cross(pa, (a[0] - pa[0], a[1] - pa[1]), pb, (b[0] - pb[0], b[1] - pb[1]))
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
        poly = poly[:i] + [x] + poly[i + 2:] if i + 1 < k else [x] + poly[1:i]
    return poly


def _on_same_border(a, b, w, h, tol: float = 2.01) -> bool:
    return ((a[0] <= tol and b[0] <= tol) or (a[0] >= w - tol and b[0] >= w - tol) or
            (a[1] <= tol and b[1] <= tol) or (a[1] >= h - tol and b[1] >= h - tol))


def _offset(poly: list) -> list:
    """Push every edge of a convex polygon out by the pixel-centre and 3x3-erosion offsets."""
    if _area2(poly) < 0:
        poly = poly[::-1]
    lines = []  # (vertex, outward normal, offset line constant, distance) per edge
    for p, q in zip(poly, poly[1:] + poly[:1]):
        dx, dy = q[0] - p[0], q[1] - p[1]
        ln = math.sqrt(dx * dx + dy * dy)
        if ln > 1e-9:
            nx, ny = dy / ln, -dx / ln  # outward for counter-clockwise
            dist = _EDGE_OFFSET_PX + (abs(nx) + abs(ny))  # the 3x3 square's support function
            lines.append((p, nx, ny, nx * p[0] + ny * p[1] + dist, dist))
    # Offset lines n . x = n . p + dist; vertex i is where lines i-1 and i meet.
    out = []
    for (_, n0x, n0y, c0, _), (p, nx, ny, c, dist) in zip(lines[-1:] + lines[:-1], lines):
        det = n0x * ny - n0y * nx
        if abs(det) > 1e-6:
            out.append(((c0 * ny - c * n0y) / det, (n0x * c - nx * c0) / det))
        else:
            out.append((p[0] + nx * dist, p[1] + ny * dist))
    return out


def _area_centroid(p: list) -> tuple[float, tuple[float, float]]:
    q = p[1:] + p[:1]
    cr = [a[0] * b[1] - b[0] * a[1] for a, b in zip(p, q)]
    area = sum(cr) / 2
    if abs(area) < 1e-12:
        return 0.0, (sum(a[0] for a in p) / len(p), sum(a[1] for a in p) / len(p))
    cx = sum((a[0] + b[0]) * c for a, b, c in zip(p, q, cr))
    cy = sum((a[1] + b[1]) * c for a, b, c in zip(p, q, cr))
    return abs(area), (cx / (6 * area), cy / (6 * area))


def _below(top, w: int, h: int, f: float, mouth) -> tuple[float, float] | None:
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
    return w / 2 + f * right / z, h / 2 + f * y / z


def _recover_bottom(poly: list, w: int, h: int, occluder: np.ndarray, f: float,
                    mouth) -> list:
    """The mouth polygon with the bottom corners the ball or the keeper hides put back.

    Where the ball and the keeper hide the whole bottom edge, the posts do not meet below
    them, so :func:`_cut_corners` cannot extend them: each top corner (off the image border)
    gives its bottom corner by :func:`_below`, which is added if it lies in the image and
    under occluder pixels. Measured on 1,101 closed-loop frames in the
    pybullet pocket world: the goal's discrete state disagreed with the analytic features'
    in 28.1 % of the frames without this, 6.5 % with it."""
    extra = []
    for top in (min(poly, key=lambda q: q[0] + q[1]), max(poly, key=lambda q: q[0] - q[1])):
        if min(top[0], top[1], w - top[0], h - top[1]) <= 2.01:
            continue  # a corner cut by the border is not the mouth's corner
        b = _below(top, w, h, f, mouth)
        # (one inside the polygon would leave the hull as it is)
        if b is not None and 0.0 <= b[0] <= w and 0.0 <= b[1] <= h and _hidden(b, occluder):
            extra.append(b)
    if not extra:
        return poly
    pts = np.array(poly + extra, np.float32)
    return [tuple(q) for q in cv2.convexHull(pts).reshape(-1, 2).tolist()]


def _polygon(hull: list | None, w: int, h: int, occluder: np.ndarray | None = None,
             f: float = 0.0, mouth=None) -> np.ndarray | None:
    """Features of one object from its hull (:func:`_hull`); the goal's (``occluder`` given)
    with the corners the occluder hides recovered (``mouth``: see :func:`_below`; ``f``:
    focal length, px)."""
    if hull is None:
        return None
    goal = occluder is not None
    if goal:
        hull = _cut_corners(hull, w, h, occluder)
    poly = _offset(hull)
    if goal and mouth is not None:
        poly = _recover_bottom(poly, w, h, occluder, f, mouth)
    poly = [(min(max(x, 0.0), w), min(max(y, 0.0), h)) for x, y in poly]
    area, (cx, cy) = _area_centroid(poly)
    if area < MIN_AREA_FRAC * w * h or not all(math.isfinite(x + y) for x, y in poly):
        return None
    hw, hh = w / 2, h / 2
    head = [area / (w * h), (cx - hw) / hw, (cy - hh) / hh]
    if goal:
        xy = [((x - hw) / hw, (y - hh) / hh) for x, y in poly]
        picks = (min(xy, key=lambda q: q[0] + q[1]), max(xy, key=lambda q: q[0] - q[1]),
                 max(xy, key=lambda q: q[0] + q[1]), min(xy, key=lambda q: q[0] - q[1]))
        return np.array(head + [v for q in picks for v in q])
    xs, ys = [x for x, _ in poly], [y for _, y in poly]
    return np.array(head + [(max(xs) - min(xs)) / w, (max(ys) - min(ys)) / h])


def _goal_hull(goal_mask: np.ndarray, ball_mask: np.ndarray) -> list | None:
    """The goal's hull, without the ring that blur and JPEG leave around the ball: orange
    blended with the green field has the goal's hue (the hull bridges the gap where the ball
    hides the goal)."""
    box = _box(goal_mask, 1)
    if box is None:
        return None
    x0, y0, x1, y1 = box
    h, w = goal_mask.shape
    # the ball's pixels that its 5x5 dilation carries into the box
    bx0, by0, bx1, by1 = max(x0 - 2, 0), max(y0 - 2, 0), min(x1 + 2, w), min(y1 + 2, h)
    near = ball_mask[by0:by1, bx0:bx1]
    goal = goal_mask[y0:y1, x0:x1]
    if cv2.countNonZero(near):
        ring = cv2.dilate(near, _KERNEL5)[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]
        goal = cv2.subtract(goal, ring)
    return _hull(goal, x0, y0)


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
    planes = cv2.split(cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    robot_mask = _mask(planes, cal, "robot")
    ball_mask = _mask(planes, cal, "ball")
    ground = (cal.camera_height_m, math.radians(cal.camera_pitch_deg), cal.ball_radius_m)
    ball = _ball(ball_mask, robot_mask, f, ground)
    mouth = (cal.camera_height_m, math.radians(cal.camera_pitch_deg), cal.goal_height_m)
    goal_hull = _goal_hull(_mask(planes, cal, "goal"), ball_mask)
    goal = None if goal_hull is None else _polygon(
        goal_hull, w, h, occluder=cv2.bitwise_or(robot_mask, ball_mask), f=f, mouth=mouth)
    box = _box(robot_mask, 1)
    robot = None if box is None else _polygon(
        _hull(robot_mask[box[1]:box[3], box[0]:box[2]], box[0], box[1]), w, h)
    return Features(
        ball=ball if ball is not None else np.zeros(FEATURE_SIZES["ball"]),
        goal=goal if goal is not None else np.zeros(FEATURE_SIZES["goal"]),
        robot=robot if robot is not None else np.zeros(FEATURE_SIZES["keeper"]),
        ball_visible=ball is not None, goal_visible=goal is not None,
        robot_visible=robot is not None)
