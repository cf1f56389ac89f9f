"""CAN traffic logging and replay through python-can's ``Logger`` / ``LogReader``.

The file format follows the suffix: ``.log`` is candump (``candump -L``, readable by
can-utils, SavvyCAN and ``cantools decode``), ``.blf`` is Vector BLF; any other suffix python-can
knows (``.asc``, ``.csv``, ``.trc``) works too. Frames the host sent are marked as transmitted
(``T`` in candump), received ones as ``R``.

:class:`CanRecorder` never blocks its caller: frames go through a bounded queue to a writer
thread; when the queue is full the frame is dropped and counted (``dropped``). Pass one to
:class:`hal.can_drive.CanDrive` (``recorder=``) to log everything the drive sends and receives.

:func:`replay` sends a recorded file onto a bus, with the recorded timing or as fast as
possible, optionally only the frames in one direction (e.g. the nodes' feedback, to feed a
drive offline). :func:`read_log` yields the recorded frames.
"""

from __future__ import annotations

import copy
import queue
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can


class CanRecorder:
    """Write CAN frames to a log file on a thread of its own.

    Args:
        path: output file; the suffix picks the format (``.log`` candump, ``.blf`` BLF).
        channel: channel name written for frames that carry none.
        queue_size: frames buffered before new ones are dropped.
    """

    def __init__(self, path: str | Path, channel: str = "can0",
                 queue_size: int = 100_000) -> None:
        self.path = Path(path)
        if not self.path.parent.exists():
            raise FileNotFoundError(f"cannot record CAN to {self.path}: folder "
                                    f"{self.path.parent} does not exist")
        kwargs = {"channel": channel} if self.path.suffix == ".log" else {}
        #: BLF numbers its channels (16 bits) and python-can takes the number from a channel
        #: name's trailing digits: a bus named like "test-...a123456" could not be written
        #: (every received frame failed to encode). One recorder records one bus, so BLF
        #: frames are written without their name, on the writer's channel 1.
        self._strip_channel = self.path.suffix.lower() == ".blf"
        self._writer = can.Logger(str(self.path), **kwargs)
        self._queue: queue.Queue[can.Message | None] = queue.Queue(maxsize=queue_size)
        self.dropped = 0
        self.written = 0
        self.errors = 0  #: frames the writer failed to encode (see last_error)
        self.last_error = ""
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="CanRecorder", daemon=True)
        self._thread.start()

    def record(self, frame: can.Message, *, rx: bool = True) -> None:
        """Queue a copy of one frame (``rx=False`` for frames this host sent); never blocks.

        A copy, because the caller may reuse or change its frame object while the writer
        thread is still encoding it."""
        if self._closed:
            return
        frame = copy.copy(frame)
        frame.is_rx = rx
        if self._strip_channel:
            frame.channel = None
        if not frame.timestamp:
            frame.timestamp = time.time()
        try:
            self._queue.put_nowait(frame)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            frame = self._queue.get()
            if frame is None:
                return
            try:
                self._writer.on_message_received(frame)
                self.written += 1
            except Exception as err:  # one bad frame must not end the recording
                self.errors += 1
                self.last_error = f"{type(err).__name__}: {err}"

    def close(self) -> None:
        """Flush the queue and close the file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join(timeout=10)
        self._writer.stop()

    def __enter__(self) -> CanRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_log(path: str | Path) -> Iterator[can.Message]:
    """Frames of a recorded file, in order (any format python-can reads)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"CAN log {path} does not exist")
    reader = can.LogReader(str(path))
    try:
        yield from reader
    finally:
        reader.stop()


def replay(path: str | Path, bus: can.BusABC, *, realtime: bool = True,
           direction: str | None = None,
           keep: Callable[[can.Message], bool] | None = None) -> int:
    """Send a recorded file onto ``bus``; returns the number of frames sent.

    Args:
        path: the recording.
        bus: where to send the frames.
        realtime: keep the recorded gaps between frames (``can.MessageSync``); else send as
            fast as possible.
        direction: ``"rx"`` or ``"tx"`` to replay only frames the recording host received /
            sent; None for all.
        keep: extra predicate on frames (e.g. only some node ids).
    """
    if direction not in (None, "rx", "tx"):
        raise ValueError(f"direction must be 'rx', 'tx' or None, got {direction!r}")
    frames: Iterator[can.Message] = read_log(path)
    if direction is not None:
        want_rx = direction == "rx"
        frames = (f for f in frames if f.is_rx == want_rx)
    if keep is not None:
        frames = (f for f in frames if keep(f))
    if realtime:
        frames = iter(can.MessageSync(frames, timestamps=True, skip=1.0))
    sent = 0
    for frame in frames:
        if frame.is_error_frame:
            continue
        bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                             is_extended_id=frame.is_extended_id,
                             is_remote_frame=frame.is_remote_frame, dlc=frame.dlc))
        sent += 1
    return sent
