"""Logs: MCAP recording, reading, replay and recovery.

Imports nothing of the project (the import contract in ``pyproject.toml``). The heavy parts
(mcap, cv2, protobuf) are imported when first used.

* :class:`~logs.recorder.Recorder` - bounded hand-off + writer thread -> MCAP (zstd chunks);
  its settings and counters in :mod:`logs.recorder_config`.
* :mod:`logs.files` - new file per run, killed runs recovered at start-up, retention.
* :mod:`logs.overlay` - the perception overlay as foxglove.ImageAnnotations.
* :mod:`logs.channels` - every topic and its schema.
* :func:`~logs.reader.read_messages` - by topic and time range, seeking or streaming.
* :func:`~logs.recover.recover` - rebuild an indexed file from one cut short.
* :func:`~logs.info.file_info` - what ``mcap info`` shows.
"""

from logs.channels import CHANNELS, ChannelSpec
from logs.errors import (
    LogDecodeError,
    LogError,
    LogFormatError,
    LogTruncatedError,
    LogWriteError,
    UnknownTopicError,
)
from logs.reader import LogMessage, read_messages, read_metadata
from logs.recorder import Recorder, RecorderConfig, RecorderStats

__all__ = [
    "CHANNELS",
    "ChannelSpec",
    "LogDecodeError",
    "LogError",
    "LogFormatError",
    "LogMessage",
    "LogTruncatedError",
    "LogWriteError",
    "Recorder",
    "RecorderConfig",
    "RecorderStats",
    "UnknownTopicError",
    "read_messages",
    "read_metadata",
]
