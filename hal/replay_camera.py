"""``camera = "replay"``: a camera that plays the frames of an MCAP recording.

    [camera]
    backend = "replay"
    path = "runs/trial.mcap"
    realtime = true        # false: as fast as the caller reads

Frames keep their recorded ``stamp_ns`` and ``seq`` (the MCAP sequence). With ``realtime``
(the default), ``read()`` waits so that frame k is returned ``(stamp_k - stamp_0) / speed``
after the first ``read()``; when the caller is late, frames are not skipped (every recorded
frame is returned once, in order). At the end of the recording ``read()`` raises
:class:`ReplayFinishedError`, or starts again when ``loop`` is set.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from hal.base import LifecycleBase
from hal.errors import DeviceNotConnectedError, HalError
from hal.types import Frame


class ReplayFinishedError(HalError):
    """The replay camera has returned every recorded frame (``loop`` is off)."""


@dataclass(frozen=True, slots=True)
class ReplayCameraConfig:
    """Config of :class:`ReplayCamera`.

    Attributes:
        path: the MCAP file to play.
        topic: the image topic.
        realtime: pace frames at their recorded times (False: as fast as possible).
        speed: playback speed factor when ``realtime`` (2.0 = twice as fast).
        loop: start again at the end instead of raising ReplayFinishedError.
        start_ns, end_ns: play only ``start_ns <= stamp < end_ns`` (0 = from the start /
            to the end).
    """

    path: str = ""
    topic: str = "/camera/image"
    realtime: bool = True
    speed: float = 1.0
    loop: bool = False
    start_ns: int = 0
    end_ns: int = 0

    def __post_init__(self) -> None:
        if not (self.speed > 0 and math.isfinite(self.speed)):
            raise ValueError(f"speed must be a positive number, got {self.speed}")
        if self.start_ns < 0 or self.end_ns < 0:
            raise ValueError("start_ns and end_ns must be >= 0 (0 = open)")


class ReplayCamera(LifecycleBase):
    """Plays recorded frames; see the module docstring."""

    def __init__(self, config: ReplayCameraConfig | None = None,
                 clock: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        super().__init__()
        self.config = config or ReplayCameraConfig()
        self._clock = clock
        self._sleep = sleep
        self._frames: Iterator | None = None
        self._t0_wall: int | None = None
        self._t0_stamp = 0
        self.frames_read = 0

    def _open(self) -> Iterator:
        from logs.reader import read_messages

        cfg = self.config
        return read_messages(cfg.path, topics=[cfg.topic], start_ns=cfg.start_ns or None,
                             end_ns=cfg.end_ns or None, seeking=False)

    def _configure(self) -> None:
        from pathlib import Path

        from logs.errors import LogError
        from logs.reader import read_metadata

        if not self.config.path:
            raise HalError("the replay camera needs a file: set [camera] path = \"run.mcap\"")
        if not Path(self.config.path).is_file():
            raise DeviceNotConnectedError(f"replay file {self.config.path} does not exist")
        try:
            read_metadata(self.config.path)
        except LogError as err:
            raise HalError(f"cannot replay {self.config.path}: {err}") from err
        self._frames = self._open()

    def _close(self) -> None:
        frames, self._frames = self._frames, None
        if frames is not None:
            frames.close()

    def _next_message(self):
        from logs.errors import LogError

        try:
            return next(self._frames)
        except StopIteration:
            return None
        except LogError as err:
            raise HalError(f"replay of {self.config.path} failed: {err}") from err

    def read(self) -> Frame:
        """The next recorded frame (waits for its time when ``realtime``).

        Raises:
            ReplayFinishedError: no frames left and ``loop`` is off.
        """
        self._require_configured("read")
        msg = self._next_message()
        if msg is None and self.config.loop and self.frames_read:
            self._frames.close()
            self._frames = self._open()
            self._t0_wall = None
            msg = self._next_message()
        if msg is None:
            raise ReplayFinishedError(
                f"{self.config.path} has no more frames on {self.config.topic} "
                f"({self.frames_read} played); set loop = true to repeat")
        if self.config.realtime:
            if self._t0_wall is None:
                self._t0_wall, self._t0_stamp = self._clock(), msg.stamp_ns
            due = self._t0_wall + (msg.stamp_ns - self._t0_stamp) / self.config.speed
            wait_s = (due - self._clock()) / 1e9
            if wait_s > 0:
                self._sleep(wait_s)
        self.frames_read += 1
        return Frame(msg.value, msg.stamp_ns, msg.sequence)
