"""Colour calibration: HSV thresholds per object, the camera's field of view, and proposing
thresholds from example images.

A calibration is a JSON file (the default, for the simulator's colours in ``spec/field.py``,
is ``perception/data/colors.json``)::

    {"hfov_deg": 80.0, "camera_height_m": 0.25, "camera_pitch_deg": 22.0,
     "ball_radius_m": 0.10, "goal_height_m": 0.30,
     "objects": {"ball":  [{"h": [3, 19], "s": [120, 255], "v": [60, 255]}],
                 "goal":  [...], "robot": [...]}}

Hue is OpenCV's 0..179 scale (degrees / 2); ``h = [lo, hi]`` with ``lo > hi`` wraps through
red (e.g. ``[170, 10]``). An object may have several ranges (their union is used). Unknown
keys are rejected so that a typo is an error, not a silently ignored setting.

Thresholds are proposed from marked frames by :mod:`perception.proposal` (``soccerbot
calibrate``).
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
