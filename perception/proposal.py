"""Proposing the three objects' colour thresholds jointly, from frames in which they are
marked (``soccerbot calibrate``).

Why jointly: a range proposed for each object on its own, from robust percentiles of its
pixels widened by a fixed margin, takes in its neighbours' colours. On frames with a real
camera's faults (white-balance cast, gamma, desaturation, vignetting, soft lens, noise,
JPEG: ``sim/testing/scenes.py``) the ball's range overlapped the goal's and the keeper's
magenta range wrapped round the hue circle into the ball's orange; perception's visibility
agreement fell to 84 % (masks 1 px inside the silhouettes) and 19 % (1 px outside).

Method, per object, in its own hue frame (hue offsets from its circular centre, so that a
range through red is no special case):

1. **Pixels.** The object's own pixels are its mask less a :data:`CORE_PX` edge (robust to a
   mask drawn a pixel or two outside the silhouette, or one that takes in the fringe that
   blur and JPEG leave). The background is every pixel farther than :data:`FRINGE_PX` from
   every mark (and outside the ``unknown`` pixels), counted against the objects marked in its
   image only. Between them lies the fringe, which counts for nothing.
2. **Start** from the robust box of the own pixels: hue 0.5th..99.5th percentile, the 1st
   percentile of saturation and of value (their upper bounds are 255).
3. **Shrink** while the box takes more of another object's pixels than
   :data:`OBJECT_BUDGET` or of the background than :data:`BACKGROUND_BUDGET` (noise), moving
   the bound that frees the most of them per own pixel lost.
4. **Widen** each bound into half the room before the nearest pixels of another class (past
   that budget), at most :data:`MAX_HUE_MARGIN` in hue and a third of the own low
   percentile in saturation and value: the boundary between two objects' colours then lies
   half-way between them, and an edge pixel counts as the object when it is about half
   covered by it. The hue bounds keep clear of the other objects' pixels at any saturation
   and value, so two objects' ranges never share a hue (their S and V ranges both reach 255).
5. **Split** two hue intervals that still meet (tails of blended pixels) where the fewest of
   their own pixels fall on the wrong side.

Then the proposal reports, per object, the share of its own pixels its range takes and the
share of every other class's, and is refused, with the reason, when two ranges overlap (or
a range overlaps a fixed one of the base calibration), when a range keeps less than
:data:`MIN_OWN` of its own pixels, or takes more than :data:`MAX_OTHER` of another object's
or :data:`MAX_BACKGROUND` of the background.

Measured from 20 pybullet frames with those faults, perception on 300 other frames: 99.3 %
visibility agreement, centroid median 0.4 px, goal corners p95 2.8 to 3.4 px, with masks
drawn 1 px inside or 1 px outside the silhouettes (the simulator's default thresholds on the
same frames: 92.7 %, corners p95 9.7 px).

:func:`dominant_hue_mask` marks an object without a mask in a close-up: pixels with
``S >= 60`` and ``V >= 40`` vote in a 180-bin hue histogram (smoothed circularly); the peak
bin and the contiguous bins above 10 % of the peak are the object.
:func:`feature_marks` marks the objects from the features perception found (the click-free
rule for a robot's own logs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from perception.calibration import HsvRange

#: A mask's edge this wide (px) is left out of the object's own pixels: a mask drawn up to
#: this far outside the silhouette, or one that takes in the blur fringe, still gives the
#: object's colour (fewer when an object's marks are all thinner than that).
CORE_PX = 4
#: Pixels this close (px) to a marked object are neither the object nor the background (the
#: fringe that blur, JPEG and a mask drawn a little inside leave around it).
FRINGE_PX = 5
#: The share of another object's (background's) pixels a range may take in as noise.
OBJECT_BUDGET, BACKGROUND_BUDGET = 1e-3, 2e-4
#: The widest margins beyond the object's own pixels: hue in OpenCV units; saturation and
#: value as a fraction of the object's own low percentile (a pixel half covered by the
#: object, half by a grey neighbour, has about half its saturation).
MAX_HUE_MARGIN, MAX_SV_MARGIN = 8, 1 / 3
#: Refusal limits: the least share of its own pixels a range must keep, the most of another
#: object's, and the most of the background.
MIN_OWN, MAX_OTHER, MAX_BACKGROUND = 0.9, 0.01, 0.005
BACKGROUND = "background"


def _circular_hue_stats(h: np.ndarray) -> tuple[float, np.ndarray]:
    """Circular mean of OpenCV hues (0..179) and each hue's signed offset from it."""
    ang = h.astype(float) * (2 * math.pi / 180)
    mean = math.atan2(np.sin(ang).mean(), np.cos(ang).mean()) * 180 / (2 * math.pi) % 180
    off = (h.astype(float) - mean + 90) % 180 - 90
    return mean, off


def dominant_hue_mask(hsv: np.ndarray, region: np.ndarray | None = None,
                      seed: np.ndarray | None = None) -> np.ndarray:
    """Pixels of the most common strongly coloured hue (see module docstring) in the image,
    or in ``region`` ((H, W) bool) of it; with ``seed`` ((H, W) bool), of the hue most
    common among the seed's pixels instead. (H, W) bool."""
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    coloured = (s >= 60) & (v >= 40)
    if region is not None:
        coloured &= np.asarray(region, bool)
    if not coloured.any():
        raise ValueError("no strongly coloured pixels in the image: mark the object with a "
                         "mask, or use an image where the object is dominant")

    def histogram(sel):
        hist = np.bincount(h[sel].ravel(), minlength=180).astype(float)[:180]
        return (np.roll(hist, 1) + 2 * hist + np.roll(hist, -1)) / 4  # circular smoothing

    hist = histogram(coloured)
    start = coloured & np.asarray(seed, bool) if seed is not None else None
    peak = int(np.argmax(histogram(start) if start is not None and start.any() else hist))
    keep = np.zeros(180, bool)
    for step in (1, -1):
        i = peak
        while hist[i % 180] >= 0.1 * hist[peak] and not keep[i % 180]:
            keep[i % 180] = True
            i += step
    return coloured & keep[h]


@dataclass(frozen=True)
class Proposal:
    """Jointly proposed thresholds and how they split the marked pixels.

    Attributes:
        ranges: the proposed range of each marked object.
        accepted: ``accepted[k][c]``: the share of class ``c``'s pixels (each object's own
            pixels, the mask less its :data:`CORE_PX` edge, and ``"background"``: pixels
            farther than :data:`FRINGE_PX` from every mark, in the images where ``k`` is
            marked) that object ``k``'s range takes.
        pixels: the number of pixels of each class.
        problems: why the ranges must not be used (empty when they may).
    """

    ranges: dict[str, HsvRange]
    accepted: dict[str, dict[str, float]]
    pixels: dict[str, int]
    problems: tuple[str, ...]

    def report(self) -> str:
        """One line per object: its range, the share of its own pixels it takes, and of every
        other class's; then the problems."""
        lines = []
        for k, r in self.ranges.items():
            others = ", ".join(f"{c} {100 * a:.2f} %" for c, a in self.accepted[k].items()
                               if c != k)
            lines.append(f"{k}: h {r.h_lo}..{r.h_hi}, s {r.s_lo}..{r.s_hi}, v {r.v_lo}..{r.v_hi}"
                         f"; takes {100 * self.accepted[k][k]:.1f} % of its {self.pixels[k]} "
                         f"pixels; of the others' pixels: {others}")
        return "\n".join(lines + [f"refused: {p}" for p in self.problems])


def _disk(r: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _class_pixels(hsv_images, masks, unknown, names, core_px, fringe_px):
    """Each object's own (core) pixels, (N, 3) uint8 HSV, and the background against each
    object: the pixels far from every mark in the images where that object is marked."""
    own = {n: [[] for _ in range(core_px + 1)] for n in names}
    background = {n: [] for n in names}
    n_background = 0
    for i, (hsv, frame, unk) in enumerate(zip(hsv_images, masks, unknown)):
        union = np.zeros(hsv.shape[:2], np.uint8)
        for n, m in frame.items():
            m = np.asarray(m, bool)
            if m.shape != hsv.shape[:2]:
                raise ValueError(f"frame {i}: the {n} mask is {m.shape[1]}x{m.shape[0]}, the "
                                 f"image {hsv.shape[1]}x{hsv.shape[0]}; they must match")
            m8 = m.astype(np.uint8)
            union |= m8
            for r in range(core_px + 1):  # thinner cores, for objects only ever seen small
                own[n][r].append(hsv[(cv2.erode(m8, _disk(r)) if r else m8) > 0])
        if unk is not None:
            union |= np.asarray(unk, bool).astype(np.uint8)
        bg = hsv[cv2.dilate(union, _disk(fringe_px)) == 0]
        n_background += len(bg)
        for n in frame:
            background[n].append(bg)
    out = {}
    for n in names:
        for r in range(core_px, -1, -1):
            px = np.concatenate(own[n][r])
            if len(px) >= 50 or r == 0:
                break
        if len(px) < 20:
            raise ValueError(f"only {len(px)} pixels of the {n} are marked; need at least 20 "
                             "(mark it in more frames, or in closer views)")
        out[n] = px
    return out, {n: np.concatenate(background[n]) for n in names}, n_background


def _hue_centre(h: np.ndarray) -> int:
    """The object's hue: the circular mean of its pixels within 20 of the histogram's peak."""
    hist = np.bincount(h, minlength=180)[:180].astype(float)
    hist = np.convolve(np.concatenate([hist[-3:], hist, hist[:3]]), np.ones(7), "valid")
    off = (h.astype(int) - int(np.argmax(hist)) + 90) % 180 - 90
    mean, _ = _circular_hue_stats(h[np.abs(off) <= 20])
    return int(round(mean)) % 180


class _Fit:
    """One object's box in its own hue frame: hue offsets ``lo..hi`` from the centre ``mu``,
    ``S >= s``, ``V >= v``; the pixels of every class as (offset, S, V) int arrays, kept only
    where they can limit a margin."""

    def __init__(self, name: str, px: dict[str, np.ndarray]):
        own = px[name]
        self.name, self.mu = name, _hue_centre(own[:, 0])
        o = self._frame(own)
        self.lo = int(math.floor(np.percentile(o[0], 0.5)))
        self.hi = int(math.ceil(np.percentile(o[0], 99.5)))
        self.s = int(np.percentile(o[1], 1))
        self.v = int(np.percentile(o[2], 1))
        self.cap_s, self.cap_v = int(MAX_SV_MARGIN * self.s), int(MAX_SV_MARGIN * self.v)
        self.sizes = {c: len(p) for c, p in px.items()}
        self.cls = {}
        for c, p in px.items():
            q = self._frame(p)
            # (a margin stops half-way to the nearest pixels of another class)
            hm = 2 * MAX_HUE_MARGIN + 1
            near = (q[0] >= self.lo - hm) & (q[0] <= self.hi + hm)
            if c == BACKGROUND:
                near &= ((q[1] >= self.s - 2 * self.cap_s - 1) &
                         (q[2] >= self.v - 2 * self.cap_v - 1))
            self.cls[c] = q[:, near]
        self.budget = {c: (0.0 if c == name else
                           (BACKGROUND_BUDGET if c == BACKGROUND else OBJECT_BUDGET) * n)
                       for c, n in self.sizes.items()}

    def _frame(self, p: np.ndarray) -> np.ndarray:
        return np.stack([(p[:, 0].astype(np.int16) - self.mu + 90) % 180 - 90,
                         p[:, 1].astype(np.int16), p[:, 2].astype(np.int16)])

    def inside(self, q, lo=None, hi=None, s=None, v=None) -> np.ndarray:
        lo, hi = self.lo if lo is None else lo, self.hi if hi is None else hi
        s, v = self.s if s is None else s, self.v if v is None else v
        return (q[0] >= lo) & (q[0] <= hi) & (q[1] >= s) & (q[2] >= v)

    def over(self, **box) -> float:
        """How far the box exceeds the budgets: the sum over classes of taken / budget - 1."""
        return sum(max(0.0, np.count_nonzero(self.inside(q, **box)) / max(self.budget[c], 1.0)
                       - 1.0) for c, q in self.cls.items() if c != self.name)

    def own(self, **box) -> int:
        return int(np.count_nonzero(self.inside(self.cls[self.name], **box)))

    def shrink(self) -> None:
        """Move the bound that frees the most of the other classes per own pixel lost, until
        the box is within every budget (or keeps less than :data:`MIN_OWN` of its pixels)."""
        total = self.sizes[self.name]
        while self.over() > 0 and self.own() >= MIN_OWN * total:
            moves = [dict(lo=self.lo + 1), dict(hi=self.hi - 1), dict(s=min(self.s + 4, 255)),
                     dict(v=min(self.v + 4, 255))]
            moves = [m for m in moves if m.get("lo", self.lo) <= m.get("hi", self.hi) and
                     m.get("s", self.s - 1) != self.s and m.get("v", self.v - 1) != self.v]
            if not moves:
                break
            base_over, base_own = self.over(), self.own()
            best = max(moves, key=lambda m: (base_over - self.over(**m)) /
                       (1.0 + base_own - self.own(**m)))
            for k, val in best.items():
                setattr(self, k, val)

    def _room(self, dist: dict[str, np.ndarray], cap: int) -> int:
        """Half the free room before the nearest pixels of another class (beyond its
        remaining budget), distances >= 1 per class; at most ``cap``."""
        room = 2 * cap + 1
        for c, d in dist.items():
            left = int(self.budget[c]) - int(np.count_nonzero(self.inside(self.cls[c])))
            if c == self.name or len(d) <= max(left, 0):
                continue
            room = min(room, int(np.partition(d, max(left, 0))[max(left, 0)]))
        return min(cap, (room - 1) // 2)

    def widen(self) -> None:
        """Widen every bound into half the room before the other classes' pixels."""
        hue, sv = {}, {}
        for c, q in self.cls.items():
            in_h = (q[0] >= self.lo) & (q[0] <= self.hi)
            # Two objects' ranges must not share a hue (S and V reach 255 in both): the hue
            # bounds keep clear of the other objects' pixels at any S and V.
            in_s = (q[1] >= self.s) & (q[2] >= self.v) if c == BACKGROUND else True
            hue.setdefault("hi", {})[c] = q[0][in_s & (q[0] > self.hi)] - self.hi
            hue.setdefault("lo", {})[c] = self.lo - q[0][in_s & (q[0] < self.lo)]
            sv.setdefault("s", {})[c] = self.s - q[1][in_h & (q[2] >= self.v) & (q[1] < self.s)]
            sv.setdefault("v", {})[c] = self.v - q[2][in_h & (q[1] >= self.s) & (q[2] < self.v)]
        grow = {"hi": self._room(hue["hi"], MAX_HUE_MARGIN),
                "lo": self._room(hue["lo"], MAX_HUE_MARGIN),
                "s": self._room(sv["s"], self.cap_s), "v": self._room(sv["v"], self.cap_v)}
        for _ in range(4):  # the corners between two widened bounds were not looked at
            box = dict(lo=self.lo - grow["lo"], hi=self.hi + grow["hi"], s=self.s - grow["s"],
                       v=self.v - grow["v"])
            if self.over(**box) <= 0:
                break
            grow = {k: g // 2 for k, g in grow.items()}
        else:
            box = {}
        for k, val in box.items():
            setattr(self, k, val)

    def own_hue_lost(self, lo: int, hi: int) -> float:
        """The share of the object's own pixels outside hue offsets ``lo..hi``."""
        o = self.cls[self.name][0]
        return float(np.count_nonzero((o < lo) | (o > hi))) / max(self.sizes[self.name], 1)

    def range(self) -> HsvRange:
        return HsvRange((self.mu + self.lo) % 180, (self.mu + self.hi) % 180,
                        max(self.s, 0), 255, max(self.v, 0), 255)


def _split(a: _Fit, b: _Fit) -> None:
    """Two objects whose hue intervals meet: put the boundary between them where the fewest
    of their own pixels fall on the wrong side (one hue apart)."""
    d = (b.mu - a.mu + 90) % 180 - 90  # b's centre in a's hue frame
    if d < 0:
        a, b, d = b, a, -d
    if a.hi < d + b.lo:
        return  # b's interval starts above a's: they do not meet on this side
    cuts = range(max(d + b.lo - 1, a.lo), min(a.hi, d + b.hi - 1) + 1)
    if not cuts:
        return
    t = min(cuts, key=lambda t: a.own_hue_lost(a.lo, t) + b.own_hue_lost(t + 1 - d, b.hi))
    a.hi, b.lo = t, t + 1 - d


def _hues(r: HsvRange) -> np.ndarray:
    h = np.arange(180)
    return ((h >= r.h_lo) & (h <= r.h_hi)) if r.h_lo <= r.h_hi else ((h >= r.h_lo) |
                                                                      (h <= r.h_hi))


def overlap(a: HsvRange, b: HsvRange) -> str | None:
    """Where two ranges share colours ("h 12..14, s 150..255, v 60..255"), or None."""
    h = np.flatnonzero(_hues(a) & _hues(b))
    s, v = (max(a.s_lo, b.s_lo), min(a.s_hi, b.s_hi)), (max(a.v_lo, b.v_lo), min(a.v_hi, b.v_hi))
    if not len(h) or s[0] > s[1] or v[0] > v[1]:
        return None
    return f"h {','.join(map(str, h[:6]))}{'...' if len(h) > 6 else ''}, s {s[0]}..{s[1]}, " \
           f"v {v[0]}..{v[1]}"


def _taken(r: HsvRange, px: np.ndarray) -> float:
    if not len(px):
        return 0.0
    h, s, v = px[:, 0], px[:, 1], px[:, 2]
    return float(np.mean(_hues(r)[h] & (s >= r.s_lo) & (s <= r.s_hi) & (v >= r.v_lo) &
                         (v <= r.v_hi)))


def propose(hsv_images: list[np.ndarray], masks: list[dict[str, np.ndarray]],
            fixed: dict[str, tuple[HsvRange, ...]] | None = None,
            unknown: list[np.ndarray | None] | None = None, core_px: int = CORE_PX,
            fringe_px: int = FRINGE_PX) -> Proposal:
    """Propose the marked objects' thresholds jointly (method: module docstring).

    Args:
        hsv_images: HSV images (OpenCV scales), each (H, W, 3) uint8.
        masks: per image, ``{object: (H, W) bool mask}`` of the objects marked in it (an
            empty mask: the object is not in view). The image's pixels far from every mark
            are background against the objects marked in it; an object absent from an
            image's dict is not known there, and that image says nothing about its colours.
        fixed: ranges of objects that are not proposed (a base calibration's), which the
            proposed ranges must not overlap.
        unknown: per image, an optional (H, W) bool mask of pixels that are neither the
            marked objects nor background (parts of an object its mark leaves out).
        core_px, fringe_px: see :data:`CORE_PX`, :data:`FRINGE_PX`.

    Returns:
        The :class:`Proposal`; its ``problems`` say why it must be refused.

    Raises:
        ValueError: no images or marks, masks of the wrong size, or too few marked pixels.
    """
    if not hsv_images or len(masks) != len(hsv_images):
        raise ValueError(f"need one mask set per image: {len(hsv_images)} images, "
                         f"{len(masks)} mask sets")
    names = tuple(dict.fromkeys(n for frame in masks for n in frame))
    if not names:
        raise ValueError("no object is marked in any frame")
    unknown = list(unknown) if unknown is not None else [None] * len(masks)
    own, background, n_background = _class_pixels(hsv_images, masks, unknown, names, core_px,
                                                  fringe_px)
    px = {n: {**own, BACKGROUND: background[n]} for n in names}  # the classes against n
    fits = {n: _Fit(n, px[n]) for n in names}
    for fit in fits.values():
        fit.shrink()
        fit.widen()
    for i, a in enumerate(names):  # (tails of blended pixels can make two intervals meet)
        for b in names[i + 1:]:
            _split(fits[a], fits[b])
    ranges = {n: fit.range() for n, fit in fits.items()}
    accepted = {k: {c: _taken(r, p) for c, p in px[k].items()} for k, r in ranges.items()}
    problems = []
    pairs = [(a, b, ranges[a], ranges[b]) for i, a in enumerate(names) for b in names[i + 1:]]
    pairs += [(a, f"{b} (base calibration)", ranges[a], rb) for a in names
              for b, rbs in (fixed or {}).items() if b not in ranges for rb in rbs]
    for a, b, ra, rb in pairs:
        where = overlap(ra, rb)
        if where:
            problems.append(f"the {a} and {b} ranges overlap at {where}")
    for k in names:
        acc = accepted[k]
        if acc[k] < MIN_OWN:
            problems.append(f"the {k} range keeps only {100 * acc[k]:.1f} % of the {k}'s pixels "
                            f"(at least {100 * MIN_OWN:.0f} % needed): its colours are those "
                            "of another object or of the background")
        for c, a in acc.items():
            limit = MAX_BACKGROUND if c == BACKGROUND else MAX_OTHER
            if c != k and a > limit:
                problems.append(f"the {k} range takes {100 * a:.2f} % of the {c}'s pixels "
                                f"(at most {100 * limit:.1f} % allowed)")
    return Proposal(ranges, accepted, {**{n: len(p) for n, p in own.items()},
                                       BACKGROUND: n_background}, tuple(problems))


def feature_marks(features, hsv: np.ndarray, base=None, clear_px: float = 5.0,
                  clear_frac: float = 0.25) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Mark the objects of a frame from the features perception found in it (the
    click-free rule of ``soccerbot calibrate --log --marks perception``).

    Regions: the ball's disc (its centre and radius), the goal's mouth polygon (its four
    corners), the keeper's bounding box (centred on its centroid). The ball's region is its
    disc less the keeper's box, the goal's its polygon less the ball's disc and the keeper's
    box, the keeper's the middle 80 % (in width and height) of its box less the ball's disc.
    Each object's mark is the pixels of its region's dominant colour
    (:func:`dominant_hue_mask`), the hue most common among the pixels the ``base``
    calibration takes for the object there (the base found the object by them): the
    bumper, the field or a post inside a region are left out. Unknown (neither an object
    nor background): each region grown by ``max(clear_px, clear_frac * its size)``, so that
    an object which the features cover only in part does not count as background.

    Args:
        features: a :class:`perception.Features`; only the objects it sees are marked.
        hsv: the frame in HSV (OpenCV scales), (H, W, 3) uint8.
        base: the :class:`perception.Calibration` that found the features (None: the
            regions' most common hue).

    Returns:
        ``({object: (H, W) bool mark} for the visible objects, (H, W) bool unknown)``.
    """
    h, w = hsv.shape[:2]
    empty = np.zeros((h, w), bool)

    def px(x, y):
        return (x + 1.0) * w / 2, (y + 1.0) * h / 2

    def draw(fill) -> np.ndarray:
        m = np.zeros((h, w), np.uint8)
        fill(m)
        return m > 0

    b, g, r = (np.asarray(v, float) for v in (features.ball, features.goal, features.robot))
    (bu, bv), rad = px(b[1], b[2]), b[3] * w
    corners = np.array([px(g[3 + 2 * k], g[4 + 2 * k]) for k in range(4)])
    (ru, rv), rw, rh = px(r[1], r[2]), r[3] * w, r[4] * h

    def box(m, share=1.0, grow=0.0):
        cv2.rectangle(m, (int(round(ru - share * rw / 2 - grow)),
                          int(round(rv - share * rh / 2 - grow))),
                      (int(round(ru + share * rw / 2 + grow)),
                       int(round(rv + share * rh / 2 + grow))), 1, -1)

    def disc(m, grow=0.0):
        cv2.circle(m, (int(round(bu)), int(round(bv))), int(round(rad + grow)), 1, -1)

    def poly(m):
        cv2.fillPoly(m, [np.round(corners).astype(np.int32)], 1)

    seen = {"ball": features.ball_visible, "goal": features.goal_visible,
            "robot": features.robot_visible}
    ball_r = draw(disc) if seen["ball"] else empty
    goal_r = draw(poly) if seen["goal"] else empty
    keeper_r = draw(box) if seen["robot"] else empty
    regions = {"ball": ball_r & ~keeper_r, "goal": goal_r & ~ball_r & ~keeper_r,
               "robot": (draw(lambda m: box(m, 0.8)) if seen["robot"] else empty) & ~ball_r}
    marks = {}
    for name, reg in regions.items():
        if not seen[name]:
            continue
        seed = None
        if base is not None:
            seed = np.any([cv2.inRange(hsv, lo, hi) > 0 for lo, hi in base.bounds(name)], axis=0)
        try:
            marks[name] = dominant_hue_mask(hsv, reg, seed)
        except ValueError:  # no coloured pixel in the region
            marks[name] = empty
    unknown = empty.copy()
    if seen["ball"]:
        unknown |= draw(lambda m: disc(m, max(clear_px, clear_frac * 2 * rad)))
    if seen["robot"]:
        unknown |= draw(lambda m: box(m, 1.0, max(clear_px, clear_frac * max(rw, rh))))
    if seen["goal"]:
        grow = int(round(max(clear_px, clear_frac * float(np.ptp(corners, axis=0).max()))))
        unknown |= cv2.dilate(goal_r.astype(np.uint8), _disk(grow)) > 0
    return marks, unknown
