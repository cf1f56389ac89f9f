"""What ``mcap info`` shows, for our files: topics, message counts, duration, sizes.

    print(format_info(file_info("run.mcap")))
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from logs.reader import SafeFile, check_file, translate_errors


@dataclass(frozen=True, slots=True)
class ChannelInfo:
    """One channel of a file: topic, encodings, message count, rate (Hz)."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    messages: int
    rate_hz: float


@dataclass(frozen=True, slots=True)
class LogInfo:
    """Summary of one file.

    Attributes:
        path: the file.
        size_bytes: file size.
        library: the writer's library string.
        messages: message count.
        chunks: chunk count.
        start_ns, end_ns: first and last message log time, ns.
        compression: compression name -> (chunks, compressed bytes, uncompressed bytes).
        channels: one entry per channel, in id order.
        metadata: names of the metadata records.
        attachments: number of attachments.
    """

    path: str
    size_bytes: int
    library: str
    messages: int
    chunks: int
    start_ns: int
    end_ns: int
    compression: dict[str, tuple[int, int, int]]
    channels: tuple[ChannelInfo, ...]
    metadata: tuple[str, ...]
    attachments: int

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9


def file_info(path: str | os.PathLike) -> LogInfo:
    """Read the summary of a complete file.

    Raises:
        LogTruncatedError: the file was cut short (run ``soccerbot logs recover``).
        LogFormatError: the file is damaged or has no summary.
    """
    from mcap.reader import SeekingReader

    path = Path(path)
    fh = SafeFile(path)
    try:
        with translate_errors(path, "reading the summary", fh=fh):
            check_file(fh, path)
            fh.seek(0)
            reader = SeekingReader(fh, record_size_limit=fh.size)
            header = reader.get_header()
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                from logs.errors import LogFormatError

                raise LogFormatError(f"{path} has no summary/statistics; run `soccerbot logs "
                                     f"recover {path} OUT.mcap` to index it")
            stats = summary.statistics
            duration_s = max(0, stats.message_end_time - stats.message_start_time) / 1e9
            channels = []
            for cid, chan in sorted(summary.channels.items()):
                schema = summary.schemas.get(chan.schema_id)
                count = stats.channel_message_counts.get(cid, 0)
                channels.append(ChannelInfo(
                    chan.topic, chan.message_encoding, schema.name if schema else "",
                    schema.encoding if schema else "", count,
                    count / duration_s if duration_s > 0 else 0.0))
            compression: dict[str, tuple[int, int, int]] = {}
            for idx in summary.chunk_indexes:
                n, c, u = compression.get(idx.compression or "none", (0, 0, 0))
                compression[idx.compression or "none"] = (
                    n + 1, c + idx.compressed_size, u + idx.uncompressed_size)
            return LogInfo(str(path), fh.size, header.library, stats.message_count,
                           stats.chunk_count, stats.message_start_time, stats.message_end_time,
                           compression, tuple(channels),
                           tuple(m.name for m in summary.metadata_indexes),
                           len(summary.attachment_indexes))
    finally:
        fh.close()


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.2f} {unit}"
        n /= 1024
    return f"{n:.2f} GiB"


def format_info(info: LogInfo) -> str:
    """The summary as text, laid out like ``mcap info``."""
    lines = [
        f"file:        {info.path}",
        f"library:     {info.library}",
        f"size:        {_size(info.size_bytes)}"
        + (f" ({_size(info.size_bytes / info.duration_s)}/s)" if info.duration_s else ""),
        f"messages:    {info.messages}",
        f"chunks:      {info.chunks}",
        f"duration:    {info.duration_s:.3f} s",
        f"start:       {info.start_ns} ns",
        f"end:         {info.end_ns} ns",
        "compression:",
    ]
    for name, (n, c, u) in sorted(info.compression.items()):
        ratio = 100.0 * c / u if u else 0.0
        lines.append(f"  {name}: [{n}/{info.chunks} chunks] [{_size(u)}/{_size(c)} "
                     f"({ratio:.1f}%)]")
    lines.append("channels:")
    width = max((len(c.topic) for c in info.channels), default=0)
    for c in info.channels:
        lines.append(f"  {c.topic:<{width}}  {c.messages:>8} msgs ({c.rate_hz:8.2f} Hz)  "
                     f"{c.schema_name} [{c.schema_encoding}/{c.message_encoding}]")
    lines.append(f"metadata:    {len(info.metadata)} ({', '.join(info.metadata)})")
    lines.append(f"attachments: {info.attachments}")
    return "\n".join(lines)
