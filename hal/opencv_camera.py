"""``OpencvCamera``: a V4L2/USB camera (or a video file) through OpenCV's ``VideoCapture``.

Registered as camera backend ``"opencv"``. ``configure()`` opens the device and sets the
requested size and rate (what the device actually delivers is reported in
:attr:`OpencvCamera.actual`); a device that cannot be opened, or opens but delivers no
frame, is a :class:`~hal.errors.DeviceNotConnectedError` that names the device and what to
check. ``read()`` blocks until the next frame (OpenCV releases the GIL while it waits, so a
capture thread does not hold up the control loop), converts BGR to RGB, resizes to the
configured size when the device ignored it, and stamps the frame with ``time.monotonic_ns()``
at the moment ``read`` returns (V4L2 buffer timestamps are not exposed portably by OpenCV).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from hal.base import LifecycleBase
from hal.errors import DeviceNotConnectedError, DeviceTimeoutError
from hal.types import Frame


@dataclass(frozen=True, slots=True)
class OpencvCameraConfig:
    """Config of :class:`OpencvCamera`.

    Attributes:
        device: ``/dev/videoN``, a camera index as a string (``"0"``), or a video file path.
        width, height: requested (and delivered) image size, pixels.
        fps: requested frame rate.
        fourcc: requested pixel format (``"MJPG"`` lets USB cameras deliver 30 fps at
            640x480 over USB 2; "" = the driver's default).
        buffer_size: driver-side frame buffers (1 = always the newest frame, lowest latency).
        read_timeout_s: a frame not delivered within this is a ``DeviceTimeoutError``.
    """

    device: str = "/dev/video0"
    width: int = 320
    height: int = 240
    fps: float = 30.0
    fourcc: str = "MJPG"
    buffer_size: int = 1
    read_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.device:
            raise ValueError("device must name a camera, e.g. /dev/video0")
        if not (8 <= self.width <= 4096 and 8 <= self.height <= 4096):
            raise ValueError(f"width and height must be in 8..4096, got "
                             f"{self.width}x{self.height}")
        if not (math.isfinite(self.fps) and 0 < self.fps <= 240):
            raise ValueError(f"fps must be in (0, 240], got {self.fps}")
        if self.fourcc and len(self.fourcc) != 4:
            raise ValueError(f"fourcc must be 4 characters (e.g. 'MJPG') or '', "
                             f"got {self.fourcc!r}")
        if self.buffer_size < 1:
            raise ValueError(f"buffer_size must be >= 1, got {self.buffer_size}")
        if not self.read_timeout_s > 0:
            raise ValueError(f"read_timeout_s must be positive, got {self.read_timeout_s}")


class OpencvCamera(LifecycleBase):
    """A camera read through ``cv2.VideoCapture`` (see the module docstring)."""

    def __init__(self, config: OpencvCameraConfig | None = None) -> None:
        super().__init__()
        self.config = config or OpencvCameraConfig()
        self._cap = None
        self._seq = -1
        self.actual: dict[str, float] = {}

    def _source(self):
        dev = self.config.device
        return int(dev) if dev.isdigit() else dev

    def _configure(self) -> None:
        import cv2

        cfg = self.config
        source = self._source()
        if isinstance(source, str) and not os.path.exists(source):
            raise DeviceNotConnectedError(
                f"camera {cfg.device} cannot be opened: no such device or file; check that "
                "it is plugged in and the path is right (ls /dev/video*)")
        cap = cv2.VideoCapture(source)
        if not cap.isOpened():
            cap.release()
            raise DeviceNotConnectedError(
                f"camera {cfg.device} cannot be opened; check that it is plugged in, that "
                f"the path is right (ls /dev/video*) and that this user may read it "
                f"(group 'video')")
        if cfg.fourcc:
            cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*cfg.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, cfg.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cfg.height)
        cap.set(cv2.CAP_PROP_FPS, cfg.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, cfg.buffer_size)
        ok, _ = cap.read()
        if not ok:
            cap.release()
            raise DeviceNotConnectedError(
                f"camera {cfg.device} opened but delivers no frames; check that no other "
                "program holds it and that it supports the requested format")
        self.actual = {"width": cap.get(cv2.CAP_PROP_FRAME_WIDTH),
                       "height": cap.get(cv2.CAP_PROP_FRAME_HEIGHT),
                       "fps": cap.get(cv2.CAP_PROP_FPS)}
        self._cap = cap

    def read(self) -> Frame:
        import cv2

        self._require_configured("read")
        cfg = self.config
        t0 = time.monotonic()
        ok, bgr = self._cap.read()
        if not ok or bgr is None:
            raise DeviceTimeoutError(f"camera {cfg.device} delivered no frame "
                                     f"(after {time.monotonic() - t0:.2f} s); is it unplugged?")
        if time.monotonic() - t0 > cfg.read_timeout_s:
            raise DeviceTimeoutError(f"camera {cfg.device} took more than "
                                     f"{cfg.read_timeout_s} s for one frame")
        if bgr.ndim == 2:
            bgr = cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR)
        if bgr.shape[:2] != (cfg.height, cfg.width):
            bgr = cv2.resize(bgr, (cfg.width, cfg.height), interpolation=cv2.INTER_AREA)
        rgb = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        self._seq += 1
        return Frame(rgb, time.monotonic_ns(), self._seq)

    def _close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
