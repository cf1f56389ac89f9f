"""Reading recorded MCAP files: messages by topic and time range, decoded.

    for msg in read_messages("run.mcap", topics=["/camera/image"], start_ns=t0, end_ns=t1):
        msg.value  # RGB uint8 array (H, W, 3) for image topics, plain JSON otherwise

Two readers over the same files:

* ``seeking=True`` (default): uses the file's index (summary and chunk indexes) to read only
  the chunks that hold the wanted topics and times, in log-time order (equal stamps on
  different topics are not guaranteed to keep their hand-off order). Needs a complete file;
  a file cut short gives :class:`~logs.errors.LogTruncatedError` (use ``soccerbot logs
  recover``, or the streaming reader).
* ``seeking=False``: reads the file front to back, in file order (the recorder writes its
  image and message queues merged by stamp, equal stamps in hand-off order), without the
  index; works on a file cut short up to the damage, then raises
  :class:`~logs.errors.LogTruncatedError`.

The time range is half-open, ``start_ns <= stamp_ns < end_ns`` (either may be None).
Decoded values: images become RGB arrays; other protobuf channels (the overlay) their
protobuf message; JSON becomes dicts/lists (``null`` for non-finite
numbers, see :mod:`logs.channels`). To get project types (``hal.types.DriveCommand`` ...),
pass ``decoders={topic: function}``; ``logs`` itself imports nothing of the project.

Every failure on a bad file is a :class:`~logs.errors.LogError` subclass that says what is
wrong; CRCs of chunks and of the summary are checked.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from logs import channels as ch
from logs.errors import LogDecodeError, LogError, LogFormatError, LogTruncatedError

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc


@dataclass(frozen=True, slots=True)
class LogMessage:
    """One recorded message.

    Attributes:
        topic: its topic.
        stamp_ns: its MCAP log time, ns (the ``stamp_ns`` it was recorded with).
        publish_ns: its MCAP publish time, ns.
        sequence: its MCAP sequence number (the frame sequence for images).
        value: the decoded payload (see the module docstring), or raw bytes if ``raw``.
    """

    topic: str
    stamp_ns: int
    publish_ns: int
    sequence: int
    value: Any


class SafeFile:
    """A read-only file whose ``read(n)`` never asks for more than what is left.

    A damaged length field can claim petabytes; plain ``read(n)`` would try to allocate
    them. Deliberately not an ``io.RawIOBase``: mcap would wrap that in a ``BufferedReader``
    that closes it when garbage-collected.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self._fh = open(path, "rb")  # noqa: SIM115 - closed by close()
        self.size = os.fstat(self._fh.fileno()).st_size

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        left = max(0, self.size - self._fh.tell())
        return self._fh.read(left if n is None or n < 0 else min(n, left))

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return self._fh.seek(offset, whence)

    def tell(self) -> int:
        return self._fh.tell()

    def close(self) -> None:
        self._fh.close()


def _mcap_errors() -> tuple[type[BaseException], ...]:
    import zstandard
    from google.protobuf.message import DecodeError
    from mcap.exceptions import McapError
    from mcap.stream_reader import CRCValidationError

    return (McapError, CRCValidationError, zstandard.ZstdError, DecodeError, struct.error,
            ValueError, KeyError, IndexError, UnicodeDecodeError, MemoryError, OverflowError,
            EOFError, TypeError, AttributeError, RecursionError)


@contextmanager
def translate_errors(path: str | os.PathLike, what: str = "reading",
                     fh: SafeFile | None = None) -> Iterator[None]:
    """Turn any low-level failure on a damaged file into a :class:`LogFormatError`.

    With ``fh``, a file without the closing magic is reported as cut short
    (:class:`LogTruncatedError`).
    """
    from mcap.exceptions import EndOfFile, InvalidMagic

    try:
        yield
    except LogError:
        raise
    except FileNotFoundError:
        raise
    except InvalidMagic as err:
        raise LogFormatError(f"{path} is not an MCAP file, or is damaged (bad magic bytes "
                             f"while {what})") from err
    except EndOfFile as err:
        raise LogTruncatedError(
            f"{path} ends in the middle of a record (cut short while {what}?); run "
            f"`soccerbot logs recover {path} OUT.mcap` to keep every complete chunk") from err
    except _mcap_errors() as err:
        if fh is not None and not _ends_with_magic(fh):
            raise LogTruncatedError(
                f"{path} is cut short (no end marker; {what} stopped at the cut: "
                f"{type(err).__name__}); run `soccerbot logs recover {path} OUT.mcap` to keep "
                "every complete chunk") from err
        raise LogFormatError(
            f"{path} is damaged or not an MCAP log ({what} failed: {type(err).__name__}: "
            f"{str(err)[:200]}); `soccerbot logs recover {path} OUT.mcap` keeps what comes "
            "before the damage") from err
    except OSError as err:
        raise LogFormatError(f"cannot read {path}: {err}") from err


def _ends_with_magic(fh: SafeFile) -> bool:
    try:
        fh.seek(max(0, fh.size - 8))
        return fh.size >= 16 and fh.read(8) == MAGIC
    except (OSError, ValueError):
        return False


def check_file(fh: SafeFile, path: str | os.PathLike) -> None:
    """Check the magic at both ends and the summary CRC of an open file.

    Raises:
        LogFormatError: not an MCAP file, or its summary is damaged.
        LogTruncatedError: the file has no end (its writer was killed).
    """
    if fh.size == 0:
        raise LogFormatError(f"{path} is empty (0 bytes); it holds no recording")
    fh.seek(0)
    if fh.read(8) != MAGIC:
        raise LogFormatError(f"{path} is not an MCAP file (bad magic at its start)")
    if fh.size < 8 + _FOOTER_LEN + 8:
        raise LogTruncatedError(f"{path} is cut short ({fh.size} bytes, no footer); run "
                                f"`soccerbot logs recover {path} OUT.mcap`")
    fh.seek(fh.size - 8 - _FOOTER_LEN)
    footer = fh.read(_FOOTER_LEN + 8)
    if footer[-8:] != MAGIC or footer[0] != 0x02:
        raise LogTruncatedError(
            f"{path} has no footer: it was cut short (writer killed or disk full); run "
            f"`soccerbot logs recover {path} OUT.mcap`, or read it with seeking=False")
    summary_start, offset_start, crc = struct.unpack("<QQI", footer[9:29])
    if crc == 0:
        return
    footer_start = fh.size - 8 - _FOOTER_LEN
    if summary_start == 0:
        summary = b""
    elif not 8 <= summary_start <= footer_start:
        raise LogFormatError(f"{path}: the footer points outside the file; the file is "
                             "damaged; try `soccerbot logs recover`")
    else:
        fh.seek(summary_start)
        summary = fh.read(footer_start - summary_start)
    actual = zlib.crc32(footer[:25], zlib.crc32(summary))
    if actual != crc:
        raise LogFormatError(f"{path}: the summary's CRC does not match; the file is damaged; "
                             f"try `soccerbot logs recover {path} OUT.mcap`")


def decode_image(data: bytes) -> np.ndarray:
    """RGB uint8 array (H, W, 3) from a serialized ``foxglove.CompressedImage``.

    Raises:
        LogDecodeError: not a CompressedImage, or its image data does not decode.
    """
    import cv2
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from google.protobuf.message import DecodeError

    try:
        msg = CompressedImage.FromString(data)
    except DecodeError as err:
        raise LogDecodeError(f"image message is not a foxglove.CompressedImage: {err}") from err
    bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3:
        raise LogDecodeError(f"image message holds no valid {msg.format or 'image'} data "
                             f"({len(msg.data)} bytes)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def decode_payload(message_encoding: str, schema_name: str, data: bytes) -> Any:
    """Decode one payload by its channel's encoding (json, or CompressedImage protobuf)."""
    if message_encoding == "json":
        try:
            return json.loads(data)
        except (UnicodeDecodeError, ValueError) as err:
            raise LogDecodeError(f"message is not valid JSON: {err}") from err
    if message_encoding == "protobuf" and schema_name == ch.IMAGE_SCHEMA_NAME:
        return decode_image(data)
    if message_encoding == "protobuf" and schema_name in ch.PROTO_CLASSES:
        from google.protobuf.message import DecodeError

        try:
            return ch.proto_class(schema_name).FromString(data)
        except DecodeError as err:
            raise LogDecodeError(f"message is not a {schema_name}: {err}") from err
    raise LogDecodeError(f"no decoder for message encoding {message_encoding!r} with schema "
                         f"{schema_name!r}; pass raw=True to get the bytes")


def _check_topics(topics: Iterable[str] | str | None) -> list[str] | None:
    if topics is None:
        return None
    topics = [topics] if isinstance(topics, str) else list(topics)
    for topic in topics:
        ch.channel(topic)  # UnknownTopicError lists the valid ones
    return topics


def read_messages(path: str | os.PathLike, topics: Iterable[str] | str | None = None,
                  start_ns: int | None = None, end_ns: int | None = None, *,
                  seeking: bool = True, raw: bool = False,
                  decoders: Mapping[str, Callable[[Any], Any]] | None = None,
                  ) -> Iterator[LogMessage]:
    """Iterate the messages of ``path`` on ``topics`` with ``start_ns <= stamp < end_ns``.

    Args:
        path: an MCAP file.
        topics: topics to read (None = all); unknown names raise UnknownTopicError.
        start_ns, end_ns: half-open time range of log times, ns (None = open).
        seeking: use the index (log-time order) or stream front to back (file order).
        raw: yield payload bytes instead of decoded values.
        decoders: topic -> function applied to the decoded value (e.g. to build hal types).

    Raises:
        LogFormatError, LogTruncatedError, LogDecodeError: the file is bad (see module doc).
        FileNotFoundError: no such file.
    """
    wanted = _check_topics(topics)
    if start_ns is not None and end_ns is not None and end_ns < start_ns:
        raise ValueError(f"end_ns ({end_ns}) is before start_ns ({start_ns})")
    decoders = dict(decoders or {})
    return _iterate(Path(path), wanted, start_ns, end_ns, seeking, raw, decoders)


def _iterate(path: Path, wanted: list[str] | None, start_ns: int | None,
             end_ns: int | None, seeking: bool, raw: bool,
             decoders: dict[str, Callable[[Any], Any]]) -> Iterator[LogMessage]:
    from mcap.reader import NonSeekingReader, SeekingReader

    fh = SafeFile(path)
    try:
        with translate_errors(path, fh=fh):
            if fh.size == 0:
                raise LogFormatError(f"{path} is empty (0 bytes); it holds no recording")
            if seeking:
                check_file(fh, path)
                fh.seek(0)
                reader = SeekingReader(fh, validate_crcs=True, record_size_limit=fh.size)
            else:
                reader = NonSeekingReader(fh, validate_crcs=True, record_size_limit=fh.size)
            records = reader.iter_messages(topics=wanted, starting_at=start_ns,
                                           ending_before=end_ns, log_time_order=seeking)
            for schema, channel, message in records:
                topic = channel.topic
                if raw:
                    value: Any = message.data
                else:
                    value = decode_payload(channel.message_encoding,
                                           schema.name if schema else "", message.data)
                    if topic in decoders:
                        value = decoders[topic](value)
                yield LogMessage(topic, message.log_time, message.publish_time,
                                 message.sequence, value)
    finally:
        fh.close()


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The run metadata record of ``path`` (``config`` parsed from JSON), streaming.

    Raises:
        LogFormatError: damaged file, or no metadata record.
    """
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    fh = SafeFile(path)
    try:
        with translate_errors(path, "reading metadata"):
            for record in StreamReader(fh, record_size_limit=fh.size).records:
                if isinstance(record, Metadata) and record.name == ch.METADATA_NAME:
                    out: dict[str, Any] = dict(record.metadata)
                    for key in ("config", "recorder_config"):
                        if key in out:
                            try:
                                out[key] = json.loads(out[key])
                            except ValueError as err:
                                raise LogDecodeError(f"{path}: metadata {key} is not JSON: "
                                                     f"{err}") from err
                    return out
    finally:
        fh.close()
    raise LogFormatError(f"{path} has no {ch.METADATA_NAME!r} metadata record; it was not "
                         "written by logs.Recorder")


def read_attachments(path: str | os.PathLike) -> dict[str, bytes]:
    """The attachments of ``path`` (name -> data), streaming: a file cut short gives those
    written before the cut.

    Raises:
        LogFormatError: the file is not an MCAP file.
    """
    from mcap.records import Attachment
    from mcap.stream_reader import StreamReader

    out: dict[str, bytes] = {}
    fh = SafeFile(path)
    try:
        records = StreamReader(fh, record_size_limit=fh.size).records
        try:
            for record in records:
                if isinstance(record, Attachment):
                    out.setdefault(record.name, bytes(record.data))
        except _mcap_errors():
            if not out and fh.size < 8:
                raise LogFormatError(f"{path} is not an MCAP file") from None
    finally:
        fh.close()
    return out
