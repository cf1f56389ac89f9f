"""The recorder's settings, its counters, and the pure helpers of its writer (file names,
stamps, image encoding); :class:`logs.recorder.Recorder` is the recorder itself."""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from logs import channels as ch


@dataclass(frozen=True, slots=True)
class RecorderConfig:
    """Config of :class:`Recorder` (loadable with ``hal.config.config_from_mapping``).

    Attributes:
        queue_size: non-image items the hand-off queue holds before dropping the oldest.
        image_queue_size: images the queue holds before dropping the oldest (bounds memory).
        chunk_bytes: close a chunk once it holds this many (uncompressed) bytes.
        chunk_duration_s: close a chunk once it has been open this long (wall time), s.
        max_file_bytes: start a new file before its data section would pass this size,
            bytes (0 = never); the summary written at its end adds about 8 KB.
        max_file_duration_s: start a new file once it spans this much message time, s
            (0 = never).
        image_format: ``"jpeg"`` (default) or ``"png"`` (lossless, larger, slower).
        jpeg_quality: 1..100.
        fsync: fsync after every chunk (survives power loss, costs disk latency).
        validate: check every JSON message against its schema (for tests; slow).
        stats_period_s: how often ``/recorder/stats`` is written, s (0 = only at finish).
        poll_s: how long the idle writer sleeps between looks at the queue, s.
    """

    queue_size: int = 16384
    image_queue_size: int = 32
    chunk_bytes: int = 512 * 1024
    chunk_duration_s: float = 0.8
    max_file_bytes: int = 0
    max_file_duration_s: float = 0.0
    image_format: Literal["jpeg", "png"] = "jpeg"
    jpeg_quality: int = 85
    fsync: bool = False
    validate: bool = False
    stats_period_s: float = 1.0
    poll_s: float = 0.002

    def __post_init__(self) -> None:
        if self.queue_size < 1 or self.image_queue_size < 1:
            raise ValueError("queue_size and image_queue_size must be at least 1")
        if self.chunk_bytes < 1 or not (0 < self.chunk_duration_s < math.inf):
            raise ValueError("chunk_bytes and chunk_duration_s must be positive")
        if self.max_file_bytes < 0 or not (0 <= self.max_file_duration_s < math.inf):
            raise ValueError("max_file_bytes and max_file_duration_s must be >= 0 (0 = off)")
        if self.image_format not in ("jpeg", "png"):
            raise ValueError(f"image_format must be 'jpeg' or 'png', got {self.image_format!r}")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {self.jpeg_quality}")
        if self.stats_period_s < 0 or not (0 < self.poll_s <= 0.1):
            raise ValueError("stats_period_s must be >= 0 and poll_s in (0, 0.1]")


@dataclass(frozen=True, slots=True)
class RecorderStats:
    """Counters of a recorder.

    Attributes:
        handed: items accepted by ``write``/``write_image``.
        written: messages written to disk (including ``/recorder/stats``).
        dropped: items dropped because a queue was full (oldest first).
        rejected: items that could not be encoded (wrong type, schema mismatch).
        lost: items handed after the recording stopped (error or finish).
        bytes: bytes written to disk over all files.
        chunks: chunks written.
        files: paths of the files written, in order.
    """

    handed: int
    written: int
    dropped: int
    rejected: int
    lost: int
    bytes: int
    chunks: int
    files: tuple[str, ...]


def rotated_path(path: Path, index: int) -> Path:
    """The path of file ``index`` (0 = ``path`` itself, then ``<stem>-001<suffix>`` ...)."""
    return path if index == 0 else path.with_name(f"{path.stem}-{index:03d}{path.suffix}")


def check_stamp(stamp_ns: Any) -> int:
    try:
        value = operator.index(stamp_ns)
    except TypeError:
        raise TypeError(f"stamp_ns must be an integer number of nanoseconds, got "
                        f"{type(stamp_ns).__name__} {stamp_ns!r}") from None
    if value < 0 or value >= 1 << 64:
        raise ValueError(f"stamp_ns must be in [0, 2**64) ns, got {value}")
    return value


def encode_image(rgb: np.ndarray, stamp_ns: int, frame_id: str | None,
                  cfg: RecorderConfig) -> bytes:
    import cv2
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    if cfg.image_format == "png":
        ok, buf = cv2.imencode(".png", bgr)
    else:
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
    if not ok:
        raise ValueError(f"OpenCV could not encode a {rgb.shape} image as {cfg.image_format}")
    msg = CompressedImage(frame_id=frame_id or "", data=buf.tobytes(), format=cfg.image_format)
    msg.timestamp.FromNanoseconds(stamp_ns)
    return msg.SerializeToString()


def json_of(obj: Any) -> str:
    import json

    return json.dumps(ch.to_jsonable(obj), sort_keys=True)
