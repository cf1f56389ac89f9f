"""Rebuild a normal, indexed MCAP file from one whose writer was killed (or that is damaged).

    report = recover("killed.mcap", "fixed.mcap")

The input is read record by record with mcap's ``StreamReader`` (``emit_chunks=True``), so a
chunk is only kept when it is complete, decompresses, and its CRC matches. Reading stops at
the first damage (a record cut short, a bad length, a bad chunk): everything before it is
written to the output with a fresh summary, chunk and message indexes, statistics and the
metadata records; everything from the damage on is dropped. A message whose channel was
defined in a lost chunk cannot be decoded and is dropped too (counted in the report).

The Go ``mcap recover`` tool is not available here; this is ours.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from logs.errors import LogError, LogFormatError
from logs.reader import MAGIC, SafeFile, _mcap_errors

#: at most this many uncompressed bytes per compressed byte are believed (zstd tops out far
#: below for real data); a larger claim is a damaged length, not a chunk
_MAX_RATIO = 2000
#: record opcodes of an MCAP data section (header, schema, channel, message, chunk, message
#: index, attachment, metadata, data end); mcap's reader skips unknown ones silently, so a
#: damaged opcode would otherwise drop a chunk from the middle without a word
_DATA_OPCODES = frozenset({0x01, 0x03, 0x04, 0x05, 0x06, 0x07, 0x09, 0x0C, 0x0F})
#: what may follow a data end: the summary's records and the footer
_SUMMARY_OPCODES = frozenset({0x02, 0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E})


class _Damage(Exception):
    """A record that cannot be where it is (damaged opcode)."""


@dataclass(frozen=True, slots=True)
class RecoverReport:
    """What ``recover`` kept.

    Attributes:
        messages: messages written to the output.
        chunks: complete chunks kept from the input.
        orphans: messages dropped because their channel or schema was lost.
        input_bytes: size of the input file.
        good_bytes: bytes of the input before the damage (all of it when undamaged).
        damage: what stopped the reading ("" when the input ended cleanly).
        complete: the input's data section ended normally (only its summary may be lost).
    """

    messages: int
    chunks: int
    orphans: int
    input_bytes: int
    good_bytes: int
    damage: str
    complete: bool


class _Output:
    """The new file: registers schemas and channels on first use, maps the old ids."""

    def __init__(self, path: Path, profile: str) -> None:
        from mcap.writer import CompressionType, Writer

        self.writer = Writer(str(path), chunk_size=1024 * 1024,
                             compression=CompressionType.ZSTD)
        self.writer.start(profile=profile, library="soccerbot-logs recover")
        self.schemas: dict = {}
        self.channels: dict = {}
        self._schema_ids: dict[int, int] = {0: 0}
        self._channel_ids: dict[int, int] = {}
        self.messages = self.orphans = 0

    def _channel_id(self, old_id: int) -> int | None:
        if old_id in self._channel_ids:
            return self._channel_ids[old_id]
        channel = self.channels.get(old_id)
        if channel is None:
            return None
        if channel.schema_id not in self._schema_ids:
            schema = self.schemas.get(channel.schema_id)
            if schema is None:
                return None
            self._schema_ids[channel.schema_id] = self.writer.register_schema(
                schema.name, schema.encoding, schema.data)
        new = self.writer.register_channel(channel.topic, channel.message_encoding,
                                           self._schema_ids[channel.schema_id],
                                           dict(channel.metadata))
        self._channel_ids[old_id] = new
        return new

    def register_all(self) -> None:
        """Register the channels that had no message, so the summary lists every one."""
        for old_id in sorted(self.channels):
            self._channel_id(old_id)

    def add(self, record: object) -> None:
        from mcap.records import Channel, Message, Schema

        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            new = self._channel_id(record.channel_id)
            if new is None:
                self.orphans += 1
                return
            self.writer.add_message(new, record.log_time, record.data, record.publish_time,
                                    record.sequence)
            self.messages += 1


def recover(src: str | os.PathLike, dst: str | os.PathLike) -> RecoverReport:
    """Write to ``dst`` every complete chunk (and record) of ``src`` before any damage.

    Raises:
        LogFormatError: ``src`` is empty or not an MCAP file (nothing can be recovered).
        ValueError: ``src`` and ``dst`` are the same file.
        FileNotFoundError: ``src`` does not exist.
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.resolve() == dst.resolve():
        raise ValueError(f"recover needs a new output file, not the input itself ({src})")
    fh = SafeFile(src)
    try:
        if fh.size == 0:
            raise LogFormatError(f"{src} is empty (0 bytes); there is nothing to recover")
        if fh.read(8) != MAGIC:
            raise LogFormatError(f"{src} is not an MCAP file (bad magic at its start); "
                                 "there is nothing to recover")
        fh.seek(0)
        return _copy(fh, src, dst)
    finally:
        fh.close()


def _cut_short(fh: SafeFile, start: int) -> bool:
    """Whether the record at ``start`` claims to run past the end of the file."""
    fh.seek(start)
    head = fh.read(9)
    if len(head) < 9:
        return True
    return start + 9 + int.from_bytes(head[1:], "little") > fh.size


def _check_opcode(fh: SafeFile, pos: int, allowed: frozenset, after_end: int = -1) -> None:
    """Raise :class:`_Damage` when the record at ``pos`` has an opcode not in ``allowed``."""
    fh.seek(pos)
    head = fh.read(1)
    fh.seek(pos)
    if not head or head[0] in allowed:
        return
    if after_end >= 0:
        raise _Damage(f"damaged record at byte {after_end}: a data end followed by a data "
                      f"record (opcode 0x{head[0]:02x}); kept what comes before it")
    raise _Damage(f"damaged record at byte {pos}: opcode 0x{head[0]:02x} does not belong in "
                  "the data section")


def _open_output(dst: Path, profile: str) -> _Output:
    try:
        return _Output(dst, profile)
    except OSError as err:
        raise LogError(f"cannot create the recovered file {dst}: {err}") from err


def _copy(fh: SafeFile, src: Path, dst: Path) -> RecoverReport:
    from mcap.exceptions import EndOfFile
    from mcap.records import Attachment, Chunk, DataEnd, Footer, Header, Metadata
    from mcap.stream_reader import StreamReader, breakup_chunk

    out: _Output | None = None
    chunks = 0
    good = 8
    damage = ""
    complete = False
    records = StreamReader(fh, emit_chunks=True, record_size_limit=fh.size).records
    try:
        while True:
            start = fh.tell()
            if start > 8:
                _check_opcode(fh, start, _DATA_OPCODES)
            try:
                record = next(records)
            except StopIteration:
                break
            if isinstance(record, Header):
                out = out or _open_output(dst, record.profile)
            elif isinstance(record, Chunk):
                if len(record.data) * _MAX_RATIO + 4096 < record.uncompressed_size:
                    raise ValueError(f"chunk at byte {start} claims "
                                     f"{record.uncompressed_size} uncompressed bytes")
                inner = breakup_chunk(record, validate_crc=True)
                out = out or _open_output(dst, "")
                for item in inner:
                    out.add(item)
                chunks += 1
            elif isinstance(record, Metadata):
                out = out or _open_output(dst, "")
                out.writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Attachment):
                out = out or _open_output(dst, "")
                out.writer.add_attachment(record.create_time, record.log_time, record.name,
                                          record.media_type, record.data)
            elif isinstance(record, (DataEnd, Footer)):
                if isinstance(record, DataEnd):
                    _check_opcode(fh, fh.tell(), _SUMMARY_OPCODES, after_end=start)
                good = fh.tell()
                complete = True
                break  # the summary that follows is rebuilt, not copied
            else:
                out = out or _open_output(dst, "")
                out.add(record)  # schema/channel/message outside chunks; indexes skipped
            good = fh.tell()
    except _Damage as err:
        damage = str(err)
    except EndOfFile:
        damage = f"the file ends inside a record at byte {good} (writer killed?)"
    except _mcap_errors() as err:
        if _cut_short(fh, good):
            damage = f"the file ends inside a record at byte {good} (writer killed?)"
        else:
            damage = f"damaged record at byte {good}: {type(err).__name__}: {str(err)[:200]}"
    out = out or _open_output(dst, "")
    try:
        out.register_all()
        out.writer.finish()
    except OSError as err:
        raise LogError(f"cannot write the recovered file {dst}: {err}") from err
    return RecoverReport(out.messages, chunks, out.orphans, fh.size, good, damage, complete)
