"""The MCAP recorder: a bounded hand-off from the control loop to one writer thread.

    with Recorder("run.mcap", run_config=cfg, seed=3) as rec:
        rec.write_image("/camera/image", frame.image, frame.stamp_ns, seq=frame.seq)
        rec.write("/perception/features", features, frame.stamp_ns)

Decisions:

* The caller's side (``write``/``write_image``) only checks the topic and the stamp, copies
  an image (``copy=True``: camera drivers may reuse their buffers) and appends to a
  ``collections.deque``: no lock, no I/O, no encoding. JSON and JPEG encoding, zstd
  compression and disk writes all happen on the writer thread.
* Two bounded queues, one for images (``image_queue_size``, about 1 s of frames: bounds
  memory) and one for everything else (``queue_size``). When one is full its oldest item is
  dropped and counted (``stats.dropped``): the loop never waits on the disk.
* A chunk is closed, compressed (zstd) and flushed to the OS when it holds ``chunk_bytes``
  or when it has been open ``chunk_duration_s`` (wall time). The defaults (512 KiB, 0.8 s)
  make a SIGKILL lose about 1 s at most (the open chunk plus what is queued): 30 fps
  320x240 JPEGs are ~10-20 KB each, so 512 KiB is about 1 s of them, and the time limit
  bounds the loss at any rate. A killed file is made whole
  again with ``soccerbot logs recover``.
* Rotation: a new file ``<stem>-001<suffix>``, ``-002`` ... starts when the current one
  reaches ``max_file_bytes`` or spans ``max_file_duration_s`` of message time (0 = off). Every
  file has every channel and the metadata record.
* An I/O error (disk full, ``RLIMIT_FSIZE``, permissions) stops the recording: ``error``
  holds a :class:`~logs.errors.LogWriteError` that says what happened, it is logged once, and
  every later hand-off returns False and is counted in ``stats.lost``. The caller keeps
  running; nothing is raised into the loop.
* ``finish()`` runs on ``with`` exit, at interpreter exit (``atexit``) and, when asked
  (``handle_signals=True``), on SIGINT/SIGTERM, after which the previous handler runs.
* The writer is a Python thread: JPEG encoding, zstd and file writes release the GIL, JSON
  encoding does not (a few microseconds per message). :meth:`Recorder.pace_with` makes it
  work only while the control loop sleeps (``robot.timing.IdleWindow``), so it never takes
  the GIL from the loop mid-cycle; at 30 Hz the loop sleeps ~90 % of the time, far more than
  the writer needs.
"""

from __future__ import annotations

import atexit
import collections
import dataclasses
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from logs import channels as ch
from logs.errors import LogWriteError, UnknownTopicError
from logs.files import lock_file
from logs.recorder_config import RecorderConfig, RecorderStats, rotated_path
from logs.recorder_config import check_stamp as _check_stamp
from logs.recorder_config import encode_image as _encode_image
from logs.recorder_config import json_of as _json_of

log = logging.getLogger(__name__)

#: bytes a message costs in a chunk besides its payload (opcode, length, header fields)
_MESSAGE_OVERHEAD = 31
#: marks a queue item that holds several messages of one topic (``write_batch``)
_BATCH = "\0batch"


class Recorder:
    """Records messages to MCAP through a bounded queue and a writer thread.

    Args:
        path: the first file (created now; its folder must exist). An existing file is
            refused unless ``overwrite`` (use :func:`logs.files.resolve_target` for a new
            name per run).
        config: queue, chunk, rotation and image settings.
        run_config: the run's configuration, stored in the metadata record.
        seed: the run's seed, stored in the metadata record.
        metadata: more metadata key/values.
        handle_signals: finish the recording on SIGINT/SIGTERM, then chain to the previous
            handler (only from the main thread).
        overwrite: truncate an existing file instead of refusing it.
        on_file: called with the path of every file the recording opens (the first one
            here, rotated ones on the writer thread), e.g. to apply a retention rule.

    Every file is held under an exclusive ``flock`` while it is written, so a start-up scan
    (:func:`logs.files.recover_unfinished`) can tell a killed run's file from a live one.

    Raises:
        LogWriteError: the first file exists (without ``overwrite``) or cannot be created.
    """

    def __init__(self, path: str | os.PathLike, config: RecorderConfig | None = None, *,
                 run_config: Any = None, seed: int | None = None,
                 metadata: Mapping[str, Any] | None = None,
                 handle_signals: bool = False, overwrite: bool = False,
                 on_file: Callable[[Path], Any] | None = None) -> None:
        self.config = cfg = config or RecorderConfig()
        self.path = Path(path)
        self._overwrite = overwrite
        self._on_file = on_file
        self._metadata = ch.run_metadata(run_config, seed, metadata)
        self._metadata["recorder_config"] = _json_of(dataclasses.asdict(cfg))
        #: topics of write(): JSON, and protobuf channels encoded from a plain message
        self._json_specs = {t: s for t, s in ch.CHANNELS.items() if s.kind != ch.KIND_IMAGE}
        self._image_specs = {t: s for t, s in ch.CHANNELS.items() if s.kind == ch.KIND_IMAGE}
        self._schema_data = {t: ch.schema_bytes(s) for t, s in ch.CHANNELS.items()}
        self._queue: collections.deque = collections.deque(maxlen=cfg.queue_size)
        self._images: collections.deque = collections.deque(maxlen=cfg.image_queue_size)
        # Caller-side counters (written only by the calling thread).
        self._handed = self._dropped = self._lost = 0
        # Writer-side counters.
        self._written = self._rejected = self._bytes_done = self._chunks = 0
        self._discarded = 0
        self._rejections: list[str] = []
        self._stopping = False
        self._stopped = False  # no more hand-offs accepted
        self._finished = False
        self._error: LogWriteError | None = None
        self._files: list[str] = []
        self._file_index = 0
        self._mcap = None
        self._fh = None
        self._seq: dict[str, int] = {}
        self._last_stamp = 0
        self._attach_queue: collections.deque = collections.deque()
        self._gate = None
        self._attachments: list[tuple] = []  # written into every file of the recording
        self._prev_handlers: dict[int, Any] = {}
        try:
            self._open_file()
        except FileExistsError:
            raise LogWriteError(
                f"{self.path} exists; the recorder never overwrites a log: pick a new name "
                "(logs.files.resolve_target) or pass overwrite=True") from None
        except OSError as err:
            raise LogWriteError(
                f"cannot create the log file {self.path}: {err.strerror or err}; "
                "check that the folder exists and is writable"
            ) from err
        self._thread = threading.Thread(target=self._run, name="logs-recorder", daemon=True)
        self._thread.start()
        atexit.register(self.finish)
        if handle_signals:
            self._install_signal_handlers()

    # ------------------------------------------------------------------ caller side
    def write(self, topic: str, message: Any, stamp_ns: int,
              publish_ns: int | None = None) -> bool:
        """Hand one message to the recorder (non-blocking, no encoding here).

        Args:
            topic: a JSON (or non-image protobuf) topic of :data:`logs.channels.CHANNELS`.
            message: dict, dataclass, list, tuple, numpy array or scalar; it must not be
                mutated afterwards (it is encoded later, on the writer thread).
            stamp_ns: message time, integer ns >= 0 (becomes the MCAP log time).
            publish_ns: publish time, ns (default ``stamp_ns``).

        Returns:
            True when queued; False when the recording has stopped (after ``finish()`` or
            an I/O error; see ``error``).

        Raises:
            UnknownTopicError: ``topic`` is not a JSON topic (images: ``write_image``).
            TypeError, ValueError: ``stamp_ns`` is not a non-negative integer.
        """
        spec = self._json_specs.get(topic)
        if spec is None:
            self._bad_topic(topic, images=False)
        if stamp_ns.__class__ is not int or stamp_ns < 0:
            stamp_ns = _check_stamp(stamp_ns)
        if self._stopped:
            self._lost += 1
            return False
        q = self._queue
        if len(q) == q.maxlen:
            self._count_drop(q)
        q.append((stamp_ns, spec, message, publish_ns, None, None, self._handed))
        self._handed += 1
        return True

    def write_batch(self, topic: str, items: list) -> bool:
        """Hand several messages of one topic at once: one queue item for all of them (the
        CAN frames of a cycle cost one hand-off, not one each). Written as one MCAP message
        each; a bad stamp rejects only its own message (counted in ``stats.rejected``).

        Args:
            topic: a JSON topic.
            items: ``(stamp_ns, message)`` pairs; the list must not be changed afterwards.

        Returns:
            True when queued (or empty); False when the recording has stopped.
        """
        spec = self._json_specs.get(topic)
        if spec is None:
            self._bad_topic(topic, images=False)
        if not items:
            return True
        if self._stopped:
            self._lost += len(items)
            return False
        q = self._queue
        if len(q) == q.maxlen:
            self._count_drop(q)
        first = items[0][0] if items[0][0].__class__ is int else 0  # for the stamp order
        q.append((first, spec, items, None, None, _BATCH, self._handed))
        self._handed += len(items)
        return True

    def write_image(self, topic: str, image: np.ndarray, stamp_ns: int, *,
                    seq: int | None = None, frame_id: str = "camera",
                    publish_ns: int | None = None, copy: bool = True) -> bool:
        """Hand one RGB image to the recorder; it is JPEG-encoded on the writer thread.

        Args:
            topic: an image topic (``"/camera/image"``).
            image: RGB ``uint8`` array, shape (height, width, 3).
            stamp_ns: capture time, integer ns >= 0.
            seq: frame sequence number (MCAP ``sequence``; default: a per-topic counter).
            frame_id: the ``CompressedImage.frame_id``.
            publish_ns: publish time, ns (default ``stamp_ns``).
            copy: copy the pixels now (about 20 us for 320x240); pass False only if the
                array is never written to again.

        Returns:
            True when queued, False when the recording has stopped.

        Raises:
            UnknownTopicError, ValueError, TypeError: bad topic, image or stamp.
        """
        spec = self._image_specs.get(topic)
        if spec is None:
            self._bad_topic(topic, images=True)
        if (image.__class__ is not np.ndarray or image.dtype != np.uint8 or image.ndim != 3
                or image.shape[2] != 3):
            raise ValueError(
                "write_image needs an RGB uint8 array of shape (height, width, 3); got "
                f"{getattr(image, 'dtype', type(image).__name__)} {getattr(image, 'shape', '')}"
            )
        if stamp_ns.__class__ is not int or stamp_ns < 0:
            stamp_ns = _check_stamp(stamp_ns)
        if self._stopped:
            self._lost += 1
            return False
        q = self._images
        if len(q) == q.maxlen:
            self._dropped += 1
        q.append((stamp_ns, spec, image.copy() if copy else image, publish_ns, seq, frame_id,
                  self._handed))
        self._handed += 1
        return True

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream",
               stamp_ns: int = 0) -> bool:
        """Attach a file to the recording (every file of it, rotated ones too), e.g. the
        policy the run acted with, so that the log replays without it. Written by the writer
        thread; returns False when the recording has stopped."""
        if self._stopped:
            self._lost += 1
            return False
        self._attach_queue.append((int(stamp_ns), str(name), str(media_type), bytes(data)))
        return True

    def write_frame(self, frame: Any, topic: str = "/camera/image", **kwargs: Any) -> bool:
        """``write_image`` for a ``hal.types.Frame`` (duck-typed: image, stamp_ns, seq)."""
        return self.write_image(topic, frame.image, frame.stamp_ns, seq=frame.seq, **kwargs)

    def _count_drop(self, q: collections.deque) -> None:
        """The queue is full: its oldest item goes when the next is appended; count it."""
        try:
            oldest = q[0]
        except IndexError:
            return
        self._dropped += len(oldest[2]) if oldest[5] is _BATCH else 1

    def _bad_topic(self, topic: str, images: bool) -> None:
        other = self._json_specs if images else self._image_specs
        if topic in other:
            use = "write" if images else "write_image"
            raise UnknownTopicError(f"topic {topic!r} is {'not ' if images else ''}an image "
                                    f"topic; use Recorder.{use}()")
        ch.channel(topic)  # raises with the list of topics

    def pace_with(self, window) -> None:
        """Let the writer encode and write only inside ``window`` (``left() -> s``,
        ``wait(timeout_s, at_least_s) -> s``, ``overdue(limit_s) -> bool``:
        ``robot.timing.IdleWindow``); it does not wait while the loop has computed for over
        10 ms (a long call does not stall the recording). ``None`` = never wait."""
        self._gate = window

    @property
    def thread(self) -> threading.Thread:
        """The writer thread (e.g. to give it a scheduling priority)."""
        return self._thread

    @property
    def error(self) -> LogWriteError | None:
        """The error that stopped the recording, or None."""
        return self._error

    @property
    def rejections(self) -> list[str]:
        """The first few reasons messages were rejected (encoding/schema errors)."""
        return list(self._rejections)

    @property
    def stats(self) -> RecorderStats:
        return RecorderStats(self._handed, self._written, self._dropped, self._rejected,
                             self._lost + self._discarded, self._bytes_done + self._file_bytes(),
                             self._chunks, tuple(self._files))

    def finish(self, timeout_s: float = 30.0) -> RecorderStats:
        """Write what is queued, close the file (indexed and summarised) and stop.

        Idempotent; safe from a signal handler. Never raises for an I/O error (see
        ``error``).
        """
        self._stopped = True
        if not self._finished:
            self._finished = True
            self._stopping = True
            if self._thread.is_alive() and self._thread is not threading.current_thread():
                self._thread.join(timeout_s)
                if self._thread.is_alive():
                    log.error("recorder writer thread did not finish within %.0f s; %s may "
                              "need `soccerbot logs recover`", timeout_s, self._fh_name())
            self._restore_signal_handlers()
            atexit.unregister(self.finish)
        return self.stats

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    # ------------------------------------------------------------------ signals
    def _install_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            raise ValueError("handle_signals=True works only when the Recorder is created "
                             "on the main thread")
        for sig in (signal.SIGINT, signal.SIGTERM):
            prev = signal.getsignal(sig)
            if prev == signal.SIG_IGN:
                continue  # an ignored signal stays ignored (e.g. under nohup)
            self._prev_handlers[sig] = prev
            signal.signal(sig, self._on_signal)

    def _restore_signal_handlers(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig, prev in self._prev_handlers.items():
            if signal.getsignal(sig) == self._on_signal:
                signal.signal(sig, prev if prev is not None else signal.SIG_DFL)

    def _on_signal(self, signum: int, frame: Any) -> None:
        prev = self._prev_handlers.get(signum)
        self.finish()
        if callable(prev):
            prev(signum, frame)
        elif prev in (None, signal.SIG_DFL):
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    # ------------------------------------------------------------------ writer side
    def _fh_name(self) -> str:
        return self._files[-1] if self._files else str(self.path)

    def _file_bytes(self) -> int:
        fh = self._fh
        try:
            return fh.tell() if fh is not None and not fh.closed else 0
        except (OSError, ValueError):
            return 0

    def _open_file(self) -> None:
        from mcap.writer import CompressionType, Writer

        path = rotated_path(self.path, self._file_index)
        mode = "wb" if self._overwrite else "xb"
        self._fh = open(path, mode)  # noqa: SIM115 - closed in _close_file
        lock_file(self._fh)
        self._files.append(str(path))
        self._mcap = Writer(self._fh, chunk_size=1 << 62, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library="soccerbot-logs")
        self._channel_ids: dict[str, int] = {}
        for topic, spec in ch.CHANNELS.items():
            sid = self._mcap.register_schema(spec.schema_name, spec.schema_encoding,
                                             self._schema_data[topic])
            meta = {"description": spec.description}
            self._channel_ids[topic] = self._mcap.register_channel(
                topic, spec.message_encoding, sid, meta)
        self._mcap.add_metadata(ch.METADATA_NAME,
                                {**self._metadata, "file_index": str(self._file_index)})
        for item in self._attachments:
            self._add_attachment(*item)
        self._fh.flush()  # header and metadata reach the OS now: a killed file is recoverable
        self._pending = 0
        self._chunk_t0 = 0.0
        self._file_t0_ns: int | None = None
        if self._on_file is not None:
            try:
                self._on_file(path)
            except Exception as err:  # noqa: BLE001 - a retention bug must not stop recording
                log.warning("on_file(%s) failed: %s", path, err)

    def _close_file(self) -> None:
        if self._mcap is None:
            return
        size = 0
        try:
            self._mcap.finish()
            self._chunks += 1 if self._pending else 0
            self._fh.flush()
            if self.config.fsync:
                os.fsync(self._fh.fileno())
            size = self._fh.tell()
        finally:
            self._mcap = None
            fh, self._fh = self._fh, None
            self._bytes_done += size
            fh.close()

    def _rotate(self) -> None:
        self._close_file()
        self._file_index += 1
        self._open_file()

    def _add_attachment(self, stamp_ns: int, name: str, media_type: str, data: bytes) -> None:
        if self._pending:
            self._flush_chunk()  # mcap closes the open chunk before an attachment
        self._mcap.add_attachment(stamp_ns, stamp_ns, name, media_type, data)
        self._fh.flush()

    def _flush_chunk(self) -> None:
        self._mcap.flush()
        if self.config.fsync:
            os.fsync(self._fh.fileno())
        self._pending = 0
        self._chunks += 1

    def _add(self, topic: str, stamp_ns: int, publish_ns: int | None, seq: int | None,
             data: bytes) -> None:
        cfg = self.config
        if self._file_t0_ns is None:
            self._file_t0_ns = stamp_ns
        elif ((cfg.max_file_bytes and self._file_bytes() + self._pending + len(data)
               > cfg.max_file_bytes)
              or (cfg.max_file_duration_s
                  and stamp_ns - self._file_t0_ns >= cfg.max_file_duration_s * 1e9)):
            self._rotate()
            self._file_t0_ns = stamp_ns
        if seq is None:
            seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        if self._pending == 0:
            self._chunk_t0 = time.monotonic()
        self._mcap.add_message(self._channel_ids[topic], stamp_ns, data,
                               stamp_ns if publish_ns is None else publish_ns,
                               seq & 0xFFFFFFFF)
        self._written += 1
        self._last_stamp = max(self._last_stamp, stamp_ns)
        self._pending += len(data) + _MESSAGE_OVERHEAD
        if (self._pending >= cfg.chunk_bytes
                or time.monotonic() - self._chunk_t0 >= cfg.chunk_duration_s):
            self._flush_chunk()

    def _encode(self, item: tuple) -> bytes:
        stamp_ns, spec, obj, _, _, frame_id, _ = item
        if spec.kind == ch.KIND_IMAGE:
            return _encode_image(obj, stamp_ns, frame_id, self.config)
        if spec.kind == ch.KIND_PROTO:
            return spec.encode(obj, stamp_ns)
        data = ch.encode_json(spec, obj)
        if self.config.validate:
            import json

            import jsonschema

            jsonschema.validate(json.loads(data), spec.json_schema)
        return data

    def _process(self, item: tuple) -> None:
        stamp_ns, spec, obj, publish_ns, seq, frame_id, _ = item
        if frame_id is _BATCH:
            for stamp, message in obj:
                try:
                    stamp = stamp if stamp.__class__ is int and stamp >= 0 else \
                        _check_stamp(stamp)
                except (TypeError, ValueError) as err:
                    self._reject(spec.topic, err)
                    continue
                self._process((stamp, spec, message, None, None, None, 0))
            return
        try:
            data = self._encode(item)
        except Exception as err:  # noqa: BLE001 - any bad message is counted, not fatal
            self._reject(spec.topic, err)
            return
        self._add(spec.topic, stamp_ns, publish_ns, seq, data)

    def _reject(self, topic: str, err: Exception) -> None:
        self._rejected += 1
        if len(self._rejections) < 20:
            text = f"{topic}: {type(err).__name__}: {str(err)[:300]}"
            self._rejections.append(text)
            log.warning("recorder rejected a message on %s", text)

    def _next_item(self) -> tuple | None:
        """The next item of the two queues in stamp order; equal stamps in hand-off order
        (item = ``(stamp, spec, payload, publish_ns, seq, frame_id, hand-off index)``)."""
        q, images = self._queue, self._images
        if q and images:
            try:
                a, b = images[0], q[0]
                return images.popleft() if (a[0], a[6]) <= (b[0], b[6]) else q.popleft()
            except IndexError:
                pass
        for source in (images, q):
            try:
                return source.popleft()
            except IndexError:
                continue
        return None

    def _write_stats(self) -> None:
        s = self.stats
        data = ch.encode_json(ch.CHANNELS["/recorder/stats"], {
            "handed": s.handed, "written": s.written, "dropped": s.dropped,
            "rejected": s.rejected, "queue_size": len(self._queue) + len(self._images)})
        self._add("/recorder/stats", self._last_stamp, None, None, data)

    def _fail(self, err: OSError) -> None:
        self._stopped = True
        self._error = LogWriteError(
            f"recording stopped: writing {self._fh_name()} failed: {err.strerror or err} "
            f"(after {self.stats.bytes} bytes, {self._written} messages). Free disk space or "
            "raise the file-size limit; the messages written so far can be restored with "
            f"`soccerbot logs recover {self._fh_name()} OUT.mcap`")
        self._error.__cause__ = err
        log.error("%s", self._error)
        self._mcap = None
        fh, self._fh = self._fh, None
        if fh is not None:
            try:
                fh.close()
            except OSError:
                pass

    def _run(self) -> None:
        cfg = self.config
        next_stats = time.monotonic() + (cfg.stats_period_s or math.inf)
        while True:
            gate = self._gate
            if (gate is not None and not self._stopping and gate.left() <= 0
                    and not gate.overdue(0.01)):
                gate.wait(0.01)  # the loop computes: encode and write when it sleeps
            item = self._next_item()
            if self._error is not None:
                if item is None and self._stopping:
                    return
                if item is None:
                    time.sleep(cfg.poll_s)
                else:
                    self._discarded += 1  # queued before the error: lost
                continue
            try:
                while self._attach_queue:
                    attachment = self._attach_queue.popleft()
                    self._attachments.append(attachment)
                    self._add_attachment(*attachment)
                if item is not None:
                    self._process(item)
                    continue
                if self._stopping:
                    self._write_stats()
                    self._close_file()
                    return
                now = time.monotonic()
                if self._pending and now - self._chunk_t0 >= cfg.chunk_duration_s:
                    self._flush_chunk()
                if now >= next_stats:
                    next_stats = now + cfg.stats_period_s
                    self._write_stats()
                time.sleep(cfg.poll_s)
            except OSError as err:
                self._fail(err)
            except Exception as err:  # noqa: BLE001 - never die silently
                self._fail(OSError(f"unexpected {type(err).__name__}: {err}"))
