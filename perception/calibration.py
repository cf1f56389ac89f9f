"""Colour calibration: HSV thresholds per object, the camera's field of view, and proposing
thresholds from example images.

A calibration is a JSON file (the default, for the simulator's colours in ``sim/field.py``,
is ``perception/data/colors.json``)::

    {"hfov_deg": 80.0, "camera_height_m": 0.25, "camera_pitch_deg": 22.0,
     "ball_radius_m": 0.10, "goal_height_m": 0.30,
     "objects": {"ball":  [{"h": [3, 19], "s": [120, 255], "v": [60, 255]}],
                 "goal":  [...], "robot": [...]}}

Hue is OpenCV's 0..179 scale (degrees / 2); ``h = [lo, hi]`` with ``lo > hi`` wraps through
red (e.g. ``[170, 10]``). An object may have several ranges (their union is used). Unknown
keys are rejected so that a typo is an error, not a silently ignored setting.

Proposing thresholds (:func:`propose_ranges`, used by ``soccerbot calibrate``): from images in
which one object is marked (a mask image) or dominant (it is the most common strongly
coloured hue), take the object's pixels, and put the range at robust percentiles (1st..99th
of hue about its circular mean, 2nd of saturation and value) widened by a margin, so that noise
and lighting changes stay inside. Dominant-colour mode: pixels with ``S >= 60`` and
``V >= 40`` vote in a 180-bin hue histogram (smoothed circularly); the peak bin and the
contiguous bins above 10 % of the peak are the object.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

OBJECTS = ("ball", "goal", "robot")
_SCALARS = ("hfov_deg", "camera_height_m", "camera_pitch_deg", "ball_radius_m", "goal_height_m")
DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "colors.json"


@dataclass(frozen=True, slots=True)
class HsvRange:
    """One HSV box (OpenCV scales: H 0..179, S and V 0..255); ``h_lo > h_hi`` wraps."""

    h_lo: int
    h_hi: int
    s_lo: int = 0
    s_hi: int = 255
    v_lo: int = 0
    v_hi: int = 255

    def __post_init__(self) -> None:
        for name, lim in (("h_lo", 179), ("h_hi", 179), ("s_lo", 255), ("s_hi", 255),
                          ("v_lo", 255), ("v_hi", 255)):
            val = getattr(self, name)
            if not isinstance(val, int) or not 0 <= val <= lim:
                raise ValueError(f"HSV range {name} must be an integer in 0..{lim}, got {val!r}")
        if self.s_lo > self.s_hi or self.v_lo > self.v_hi:
            raise ValueError(f"HSV range needs s_lo <= s_hi and v_lo <= v_hi, got {self}")

    def bounds(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``cv2.inRange`` (low, high) pairs; two when the hue range wraps."""
        def pair(h0, h1):
            return (np.array([h0, self.s_lo, self.v_lo], np.uint8),
                    np.array([h1, self.s_hi, self.v_hi], np.uint8))
        if self.h_lo <= self.h_hi:
            return [pair(self.h_lo, self.h_hi)]
        return [pair(self.h_lo, 179), pair(0, self.h_hi)]

    def to_mapping(self) -> dict[str, list[int]]:
        return {"h": [self.h_lo, self.h_hi], "s": [self.s_lo, self.s_hi],
                "v": [self.v_lo, self.v_hi]}

    @classmethod
    def from_mapping(cls, m: dict) -> HsvRange:
        unknown = set(m) - {"h", "s", "v"}
        if unknown:
            raise ValueError(f"unknown HSV range keys {sorted(unknown)}; valid: h, s, v")
        if "h" not in m:
            raise ValueError("an HSV range needs 'h': [lo, hi]")
        try:
            h, s, v = (list(m.get(k, [0, 255 if k != "h" else 179])) for k in "hsv")
            return cls(int(h[0]), int(h[1]), int(s[0]), int(s[1]), int(v[0]), int(v[1]))
        except (TypeError, IndexError) as err:
            raise ValueError(f"HSV range values must be [lo, hi] pairs, got {m!r}") from err


@dataclass(frozen=True, slots=True)
class Calibration:
    """Thresholds per object and the camera's horizontal field of view.

    Attributes:
        ball, goal, robot: the object's HSV ranges (union).
        hfov_deg: horizontal field of view of the camera (the ball's sphere fit needs it; the
            principal point is assumed at the image centre, square pixels).
        camera_height_m, camera_pitch_deg: the camera's height above the ground and downward
            tilt; with ``ball_radius_m`` they fix the size of a ball resting on the ground, so
            a ball cut by the border or an occluder is fitted from its direction alone.
        goal_height_m: height of the goal's mouth; with the camera's height and pitch it
            places a bottom corner of the mouth hidden behind the ball below its top corner.
    """

    ball: tuple[HsvRange, ...]
    goal: tuple[HsvRange, ...]
    robot: tuple[HsvRange, ...]
    hfov_deg: float = 80.0
    camera_height_m: float = 0.25
    camera_pitch_deg: float = 22.0
    ball_radius_m: float = 0.10
    goal_height_m: float = 0.30
    _bounds: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not 1.0 <= float(self.hfov_deg) <= 170.0:
            raise ValueError(f"hfov_deg must be in [1, 170], got {self.hfov_deg}")
        if not 0 < self.ball_radius_m < self.camera_height_m:
            raise ValueError("need 0 < ball_radius_m < camera_height_m, got "
                             f"{self.ball_radius_m} and {self.camera_height_m}")
        if not self.goal_height_m > 0:
            raise ValueError(f"goal_height_m must be > 0, got {self.goal_height_m}")
        if not -90.0 < self.camera_pitch_deg < 90.0:
            raise ValueError(f"camera_pitch_deg must be in (-90, 90), got "
                             f"{self.camera_pitch_deg}")
        for name in OBJECTS:
            ranges = getattr(self, name)
            if not ranges or not all(isinstance(r, HsvRange) for r in ranges):
                raise ValueError(f"calibration for {name!r} needs at least one HsvRange")
            self._bounds[name] = [b for r in ranges for b in r.bounds()]

    @property
    def hfov_rad(self) -> float:
        return math.radians(self.hfov_deg)

    def bounds(self, name: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """``cv2.inRange`` bounds of one object (precomputed)."""
        return self._bounds[name]

    def replace(self, **ranges: tuple[HsvRange, ...]) -> Calibration:
        """A copy with some objects' ranges replaced."""
        kw = {k: getattr(self, k) for k in OBJECTS}
        kw.update(ranges)
        return Calibration(**kw, **{k: getattr(self, k) for k in _SCALARS})

    def to_mapping(self) -> dict:
        return {**{k: getattr(self, k) for k in _SCALARS},
                "objects": {k: [r.to_mapping() for r in getattr(self, k)] for k in OBJECTS}}

    @classmethod
    def from_mapping(cls, m: dict) -> Calibration:
        unknown = set(m) - {*_SCALARS, "objects"}
        if unknown:
            raise ValueError(f"unknown calibration keys {sorted(unknown)}; "
                             f"valid: {', '.join((*_SCALARS, 'objects'))}")
        objs = m.get("objects")
        if not isinstance(objs, dict):
            raise ValueError("calibration needs 'objects': {ball: [...], goal: [...], "
                             "robot: [...]}")
        bad = set(objs) - set(OBJECTS)
        missing = set(OBJECTS) - set(objs)
        if bad or missing:
            raise ValueError(f"calibration objects must be exactly {list(OBJECTS)}; "
                             f"unknown {sorted(bad)}, missing {sorted(missing)}")
        ranges = {k: tuple(HsvRange.from_mapping(r) for r in objs[k]) for k in OBJECTS}
        try:
            scalars = {k: float(m[k]) for k in _SCALARS if k in m}
        except (TypeError, ValueError) as err:
            raise ValueError(f"calibration numbers must be numbers: {err}") from err
        return cls(**ranges, **scalars)


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration JSON file (raises ``FileNotFoundError`` or ``ValueError``)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from err
    try:
        return Calibration.from_mapping(data)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from err


def save_calibration(cal: Calibration, path: str | Path) -> None:
    Path(path).write_text(json.dumps(cal.to_mapping(), indent=2) + "\n")


@lru_cache(maxsize=1)
def default_calibration() -> Calibration:
    """The thresholds for the simulator's colours (``perception/data/colors.json``)."""
    return load_calibration(DEFAULT_PATH)


# --- proposing thresholds ---------------------------------------------------------------------
def _circular_hue_stats(h: np.ndarray) -> tuple[float, np.ndarray]:
    """Circular mean of OpenCV hues (0..179) and each hue's signed offset from it."""
    ang = h.astype(float) * (2 * math.pi / 180)
    mean = math.atan2(np.sin(ang).mean(), np.cos(ang).mean()) * 180 / (2 * math.pi) % 180
    off = (h.astype(float) - mean + 90) % 180 - 90
    return mean, off


def dominant_hue_mask(hsv: np.ndarray) -> np.ndarray:
    """Pixels of the most common strongly coloured hue (see module docstring), (H, W) bool."""
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    coloured = (s >= 60) & (v >= 40)
    if not coloured.any():
        raise ValueError("no strongly coloured pixels in the image: mark the object with a "
                         "mask, or use an image where the object is dominant")
    hist = np.bincount(h[coloured].ravel(), minlength=180).astype(float)[:180]
    hist = (np.roll(hist, 1) + 2 * hist + np.roll(hist, -1)) / 4  # circular smoothing
    peak = int(np.argmax(hist))
    keep = np.zeros(180, bool)
    for step in (1, -1):
        i = peak
        while hist[i % 180] >= 0.1 * hist[peak] and not keep[i % 180]:
            keep[i % 180] = True
            i += step
    return coloured & keep[h]


def propose_ranges(hsv_images: list[np.ndarray], masks: list[np.ndarray | None],
                   hue_margin: int = 4, sv_margin: int = 40) -> HsvRange:
    """Propose one HSV range from the object's pixels in several images.

    Args:
        hsv_images: HSV images (OpenCV scales), each (H, W, 3) uint8.
        masks: per image, a (H, W) bool mask of the object, or None to use the dominant hue.
        hue_margin: widening of the hue range, OpenCV units (2 degrees each).
        sv_margin: widening below the low percentile of saturation and value.

    Returns:
        The proposed range.
    """
    picked = []
    for hsv, mask in zip(hsv_images, masks):
        m = dominant_hue_mask(hsv) if mask is None else np.asarray(mask, bool)
        if m.shape != hsv.shape[:2]:
            raise ValueError(f"mask shape {m.shape} does not match image {hsv.shape[:2]}")
        picked.append(hsv[m])
    px = np.concatenate(picked) if picked else np.zeros((0, 3), np.uint8)
    if len(px) < 20:
        raise ValueError(f"only {len(px)} object pixels found; need at least 20 "
                         "(mark the object or use closer views)")
    mean, off = _circular_hue_stats(px[:, 0])
    lo_off, hi_off = np.percentile(off, [1, 99])
    h_lo = int(math.floor(mean + lo_off - hue_margin)) % 180
    h_hi = int(math.ceil(mean + hi_off + hue_margin)) % 180
    s_lo = int(max(0, np.percentile(px[:, 1], 2) - sv_margin))
    v_lo = int(max(0, np.percentile(px[:, 2], 2) - sv_margin))
    return HsvRange(h_lo, h_hi, s_lo, 255, v_lo, 255)
