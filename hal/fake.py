"""Hand-written fake backends: a drive and a camera with no hardware behind them.

They are real backends (registered as ``"fake"``), used by tests and by users who want to run
the loop without a simulator. The fake drive applies each command instantly and reports it
back as measured; the fake camera serves a fixed or injected image.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hal.base import DriveBase, LifecycleBase
from hal.errors import HalError
from hal.types import NUM_MODULES, DriveCommand, DriveLimits, DriveState, Frame, WheelState
from spec.field import MODULE_STEER_LIMIT_RAD
from spec.kinematics import MODULE_SPEED_LIMIT_MPS


@dataclass(frozen=True, slots=True)
class FakeDriveConfig:
    """Config of :class:`FakeDrive`.

    Attributes:
        max_speed_mps: rim-speed limit the drive clips to (default: the fastest wheel of
            any of the 7 actions, :data:`spec.kinematics.MODULE_SPEED_LIMIT_MPS`).
        max_steer_rad: steering limit the drive clips to.
    """

    max_speed_mps: float = MODULE_SPEED_LIMIT_MPS
    max_steer_rad: float = MODULE_STEER_LIMIT_RAD

    def __post_init__(self) -> None:
        DriveLimits(self.max_speed_mps, self.max_steer_rad)  # validates


class FakeDrive(DriveBase):
    """A drive whose measured state is the last applied command.

    ``inject_fault(text)`` makes every following ``read()`` report that drive fault, for
    testing what reacts to faults.
    """

    def __init__(self, config: FakeDriveConfig | None = None,
                 clock: Callable[[], int] = time.monotonic_ns) -> None:
        self.config = config or FakeDriveConfig()
        super().__init__(DriveLimits(self.config.max_speed_mps, self.config.max_steer_rad))
        self._clock = clock
        self._faults: tuple[str, ...] = ()
        self.writes = 0

    def inject_fault(self, text: str | None) -> None:
        self._faults = (text,) if text else ()

    def _write(self, applied: DriveCommand) -> None:
        self.writes += 1

    def _deactivate(self) -> None:
        self._last_applied = DriveCommand.stop(tuple(self._last_applied.steers()))

    def _read(self) -> DriveState:
        t = self._clock()
        cmd = self._last_applied
        modules = tuple(WheelState(m.speed_mps, m.steer_rad, t, t) for m in cmd.modules)
        return DriveState(modules, t, self._faults, self.is_active)


@dataclass(frozen=True, slots=True)
class FakeCameraConfig:
    """Config of :class:`FakeCamera`.

    Attributes:
        width, height: image size in pixels.
        fps: nominal frame rate; ``read()`` stamps frames ``1/fps`` apart when ``paced``.
        paced: sleep to keep the frame rate (off for tests in simulated time).
    """

    width: int = 320
    height: int = 240
    fps: float = 30.0
    paced: bool = False

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"width and height must be positive, got {self.width}x{self.height}")
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise ValueError(f"fps must be positive, got {self.fps}")


class FakeCamera(LifecycleBase):
    """A camera that returns an injected image (default: an empty green field).

    ``freeze()`` makes ``read()`` return the same frame again (same stamp and sequence
    number), as a stalled real camera does.
    """

    def __init__(self, config: FakeCameraConfig | None = None,
                 clock: Callable[[], int] = time.monotonic_ns) -> None:
        super().__init__()
        self.config = config or FakeCameraConfig()
        self._clock = clock
        self._image = np.zeros((self.config.height, self.config.width, 3), np.uint8)
        self._image[...] = (26, 115, 31)
        self._seq = -1
        self._frozen: Frame | None = None
        self._last: Frame | None = None

    def set_image(self, image: np.ndarray) -> None:
        Frame(image, 0, 0)  # validates shape and dtype
        self._image = image

    def freeze(self, frozen: bool = True) -> None:
        self._frozen = self._last if frozen else None

    def read(self) -> Frame:
        self._require_configured("read")
        if self._frozen is not None:
            return self._frozen
        if self.config.paced:
            time.sleep(1.0 / self.config.fps)
        self._seq += 1
        self._last = Frame(self._image, self._clock(), self._seq)
        return self._last

    def _configure(self) -> None:
        if self._image.shape[:2] != (self.config.height, self.config.width):
            raise HalError("injected image does not match the configured resolution")


__all__ = ["FakeCamera", "FakeCameraConfig", "FakeDrive", "FakeDriveConfig", "NUM_MODULES"]
