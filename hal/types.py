"""Typed data that crosses package boundaries.

Units are SI and names say them. Timestamps are integer nanoseconds (``time.monotonic_ns()``
on the robot, simulated time in the simulator). Wheel modules are always in the order of
:data:`MODULE_NAMES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Order of the four wheel modules everywhere in the project.
MODULE_NAMES: tuple[str, str, str, str] = ("front_left", "front_right", "rear_left", "rear_right")
NUM_MODULES = 4


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Set-point of one wheel module.

    Attributes:
        speed_mps: wheel rim speed along the wheel's rolling direction, m/s (negative = back).
        steer_rad: steering angle of the module about the vertical axis, rad, 0 = straight
            ahead, positive = to the left (counter-clockwise seen from above).
    """

    speed_mps: float
    steer_rad: float


@dataclass(frozen=True, slots=True)
class DriveCommand:
    """One set-point per wheel module, in :data:`MODULE_NAMES` order."""

    modules: tuple[WheelCommand, WheelCommand, WheelCommand, WheelCommand]

    def __post_init__(self) -> None:
        if len(self.modules) != NUM_MODULES:
            raise ValueError(
                f"DriveCommand needs {NUM_MODULES} wheel modules {MODULE_NAMES}, "
                f"got {len(self.modules)}"
            )

    @classmethod
    def stop(cls, steer_rad: tuple[float, ...] | None = None) -> DriveCommand:
        """Zero speed on every module (steering held at ``steer_rad`` or straight)."""
        steer = steer_rad if steer_rad is not None else (0.0,) * NUM_MODULES
        return cls(tuple(WheelCommand(0.0, float(s)) for s in steer))  # type: ignore[arg-type]

    @classmethod
    def from_arrays(cls, speed_mps: np.ndarray, steer_rad: np.ndarray) -> DriveCommand:
        """Build from two length-4 arrays."""
        return cls(
            tuple(WheelCommand(float(v), float(s)) for v, s in zip(speed_mps, steer_rad))  # type: ignore[arg-type]
        )

    def speeds(self) -> np.ndarray:
        """Module speeds, shape (4,), m/s."""
        return np.array([m.speed_mps for m in self.modules], dtype=float)

    def steers(self) -> np.ndarray:
        """Module steering angles, shape (4,), rad."""
        return np.array([m.steer_rad for m in self.modules], dtype=float)

    def is_finite(self) -> bool:
        return all(math.isfinite(m.speed_mps) and math.isfinite(m.steer_rad) for m in self.modules)


@dataclass(frozen=True, slots=True)
class WheelState:
    """Measured state of one wheel module.

    Attributes:
        speed_mps: measured rim speed, m/s.
        steer_rad: measured steering angle, rad.
        speed_stamp_ns: time of the speed measurement.
        steer_stamp_ns: time of the steering measurement.
        faults: human-readable fault names of this module (empty when healthy).
    """

    speed_mps: float
    steer_rad: float
    speed_stamp_ns: int
    steer_stamp_ns: int
    faults: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class DriveState:
    """Measured state of the whole drive.

    Attributes:
        modules: per-module state in :data:`MODULE_NAMES` order.
        stamp_ns: when this state was read.
        faults: drive-level faults (e.g. a CAN node lost); empty when healthy.
        active: whether motion is enabled.
    """

    modules: tuple[WheelState, ...]
    stamp_ns: int
    faults: tuple[str, ...] = ()
    active: bool = False

    @property
    def has_fault(self) -> bool:
        return bool(self.faults) or any(m.faults for m in self.modules)

    def all_faults(self) -> tuple[str, ...]:
        out = list(self.faults)
        for name, module in zip(MODULE_NAMES, self.modules):
            out.extend(f"{name}: {f}" for f in module.faults)
        return tuple(out)


@dataclass(frozen=True, slots=True)
class DriveLimits:
    """Limits a drive clips commands to.

    Attributes:
        max_speed_mps: largest |rim speed|.
        max_steer_rad: largest |steering angle|.
    """

    max_speed_mps: float
    max_steer_rad: float

    def __post_init__(self) -> None:
        if not (self.max_speed_mps > 0 and math.isfinite(self.max_speed_mps)):
            raise ValueError(f"max_speed_mps must be a positive number, got {self.max_speed_mps}")
        if not (0 < self.max_steer_rad <= math.pi):
            raise ValueError(f"max_steer_rad must be in (0, pi], got {self.max_steer_rad}")


@dataclass(frozen=True, slots=True)
class Frame:
    """One camera image.

    Attributes:
        image: RGB image, ``uint8``, shape (height, width, 3).
        stamp_ns: capture time, integer nanoseconds.
        seq: sequence number, increasing by one per captured frame.
    """

    image: np.ndarray = field(repr=False)
    stamp_ns: int
    seq: int

    def __post_init__(self) -> None:
        img = self.image
        ok = isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 3
        if not ok or img.shape[2] != 3:
            raise ValueError(
                "Frame.image must be a uint8 array of shape (height, width, 3) in RGB; got "
                f"{getattr(img, 'dtype', type(img))} {getattr(img, 'shape', '')}"
            )

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])
