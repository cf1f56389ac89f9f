"""MAVLink on the wire: the frames of one datagram, and message signing as specified.

Two pure-ish parts that :mod:`robot.telemetry` builds on:

* :func:`parse_datagram` takes one UDP datagram on its own (no bytes are carried from one
  datagram into the next), finds every well-formed MAVLink 1/2 frame in it and reports the
  rest as junk. A start byte whose frame does not fit, has an unknown incompatibility flag, an
  unknown message id or a bad CRC costs one byte: the search goes on at the next start byte,
  so a valid frame after garbage in the same datagram is still found, and garbage never
  delays a later datagram.
* :class:`SigningState` checks signed frames the way the MAVLink 2 message-signing
  specification describes (https://mavlink.io/en/guide/message_signing.html):

  - the signature (first 48 bits of ``sha256(key + frame without the signature)``) is checked
    first; only a frame that verifies may touch the state of its stream (link id, system id,
    component id), so a forged frame cannot move a stream's timestamp;
  - a known stream needs a timestamp newer than its last accepted one;
  - a new stream is refused when its timestamp is more than a minute behind ours;
  - our own timestamp (10 us units since 2015-01-01 GMT) starts from the larger of the wall
    clock and the stored one, follows the wall clock and the newest accepted timestamp, and
    grows by one per message sent (pymavlink adds the one);
  - the last accepted timestamp of every stream and our own are kept in a small state file
    beside the key (written atomically: temporary file, fsync, rename), so a frame captured
    during an earlier run is refused after a restart even within that minute.

The secret key is ``sha256(passphrase)`` of the passphrase in the key file, the derivation of
MAVProxy's ``signing key PASSPHRASE``. :func:`load_key` refuses, as ssh refuses a private key,
a key file that is missing, empty, not a regular file, or readable by others.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import os
import re
import stat
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mav2

from hal.errors import ConfigError

SIGNING_EPOCH_S = 1420070400  # 2015-01-01 00:00:00 GMT, the signing clock's zero
TICKS_PER_S = 100_000  # signing timestamps count 10 us units
NEW_STREAM_WINDOW = 60 * TICKS_PER_S  # a new stream may be at most a minute behind us
MAX_TIMESTAMP = (1 << 48) - 1

STX_V1, STX_V2 = 0xFE, 0xFD
HEADER_V1, HEADER_V2 = 6, 10
CRC_LEN, SIGNATURE_LEN = 2, 13
_START = re.compile(b"[\xfd\xfe]")

#: verdicts of :meth:`SigningState.verify` ("" = accepted)
UNSIGNED, BAD_SIGNATURE, OLD_TIMESTAMP = "unsigned", "bad_signature", "old_timestamp"


def signing_timestamp_now(wall: Callable[[], float] = time.time) -> int:
    """A MAVLink signing timestamp for now: 10 us units since 2015-01-01 GMT."""
    return int((max(wall(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * TICKS_PER_S)


@dataclass(frozen=True, slots=True)
class WireFrame:
    """One decoded frame and its bytes.

    Attributes:
        msg: the pymavlink message.
        raw: the whole frame, header to signature, as received.
    """

    msg: Any
    raw: bytes

    @property
    def signed(self) -> bool:
        return self.raw[0] == STX_V2 and bool(self.raw[2] & mav2.MAVLINK_IFLAG_SIGNED)


def _frame_length(data: bytes, i: int) -> int:
    """Length of the frame that starts at ``data[i]`` (0: not a possible frame start)."""
    if data[i] == STX_V2:
        if len(data) - i < HEADER_V2 + CRC_LEN:
            return 0
        flags = data[i + 2]
        if flags & ~mav2.MAVLINK_IFLAG_SIGNED:
            return 0  # an incompatibility flag we do not understand: the frame must be dropped
        return HEADER_V2 + data[i + 1] + CRC_LEN + (SIGNATURE_LEN if flags else 0)
    if len(data) - i < HEADER_V1 + CRC_LEN:
        return 0
    return HEADER_V1 + data[i + 1] + CRC_LEN


def parse_datagram(decoder: mav2.MAVLink, data: bytes) -> tuple[list[WireFrame], int]:
    """Every well-formed frame of one datagram, and how many bytes were junk.

    Args:
        decoder: a pymavlink ``MAVLink`` used only for ``decode`` (CRC and payload); it must
            have no signing key, signatures are checked by :class:`SigningState`.
        data: one datagram.

    Returns:
        ``(frames, junk)``: the frames in order, and the number of bytes that belonged to no
        frame (0 for a clean datagram).
    """
    frames: list[WireFrame] = []
    junk, i, n = 0, 0, len(data)
    while i < n:
        if data[i] != STX_V1 and data[i] != STX_V2:
            m = _START.search(data, i)
            j = m.start() if m is not None else n
            junk += j - i
            i = j
            continue
        length = _frame_length(data, i)
        msg = None
        if length and i + length <= n:
            raw = data[i:i + length]
            try:
                msg = decoder.decode(bytearray(raw))
            except Exception:  # noqa: BLE001 - whatever pymavlink cannot decode is junk
                msg = None
            if isinstance(msg, mav2.MAVLink_unknown):
                msg = None  # no CRC extra to check it by: cannot tell it from junk
        if msg is None:
            junk += 1
            i += 1
            continue
        frames.append(WireFrame(msg, raw))
        i += length
    return frames, junk


# ---- the key ----------------------------------------------------------------------------------
def load_key(path: str | Path) -> bytes:
    """The 32-byte signing key: ``sha256`` of the passphrase in ``path`` (whitespace stripped).

    Raises:
        ConfigError: the file is missing, not a regular file, readable or writable by group
            or others (``chmod 600`` it), unreadable or empty. The message never holds the key.
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError as err:
        raise ConfigError(f"telemetry.key_file {path} does not exist; create it with a "
                          f"passphrase: (umask 077; echo PASSPHRASE > {path})") from err
    except OSError as err:
        raise ConfigError(f"telemetry.key_file {path} cannot be read ({err.strerror})") from err
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"telemetry.key_file {path} is not a regular file")
    if st.st_mode & 0o077:
        raise ConfigError(f"telemetry.key_file {path} is accessible by others (mode "
                          f"{stat.S_IMODE(st.st_mode):04o}); run: chmod 600 {path}")
    try:
        text = path.read_text().strip()
    except (OSError, UnicodeDecodeError) as err:
        why = err.strerror if isinstance(err, OSError) else "not text"
        raise ConfigError(f"telemetry.key_file {path} cannot be read ({why})") from err
    if not text:
        raise ConfigError(f"telemetry.key_file {path} is empty; write a passphrase into it")
    return hashlib.sha256(text.encode()).digest()


def state_path_for(key_file: str | Path) -> Path:
    """The signing state file beside the key: ``KEY.state``."""
    key_file = Path(key_file)
    return key_file.with_name(key_file.name + ".state")


# ---- signing ----------------------------------------------------------------------------------
class SigningState:
    """Signature and timestamp checks of incoming frames; our own signing timestamp.

    Args:
        key: the 32-byte secret key.
        signing: the pymavlink ``MAVLinkSigning`` of the sending ``MAVLink`` object; its
            ``timestamp`` is our own timestamp (pymavlink adds one per message it signs).
        state_path: the state file (None: nothing kept across restarts).
        wall: the wall clock, s since 1970 (``time.time``).

    Raises:
        ConfigError: the state file is corrupt or cannot be written (checked at once).
    """

    def __init__(self, key: bytes, signing, state_path: Path | None,
                 wall: Callable[[], float] = time.time) -> None:
        self._key = key
        self._signing = signing
        self._path = state_path
        self._wall = wall
        self.streams: dict[tuple[int, int, int], int] = {}
        stored = self._load()
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = 0
        signing.timestamp = min(max(signing_timestamp_now(wall), stored + 1), MAX_TIMESTAMP)
        self._dirty = True
        if self._path is not None:
            try:
                self.save()
            except OSError as err:
                raise ConfigError(
                    f"the signing state file {self._path} cannot be written ({err.strerror}); "
                    "the key's folder must be writable by this user (it keeps the last "
                    "timestamps so that old frames are refused after a restart)") from err

    @property
    def timestamp(self) -> int:
        """Our own signing timestamp (the next message is signed with it)."""
        return self._signing.timestamp

    def verify(self, frame: WireFrame) -> str:
        """Check one frame: ``""`` if it is signed with our key and new, else the cause.

        Only a frame whose signature checks out updates its stream's timestamp (and ours).
        """
        raw = frame.raw
        if not frame.signed:
            return UNSIGNED
        digest = hashlib.sha256(self._key + raw[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, raw[-6:]):
            return BAD_SIGNATURE
        stamp = int.from_bytes(raw[-12:-6], "little")
        stream = (raw[-13], frame.msg.get_srcSystem(), frame.msg.get_srcComponent())
        last = self.streams.get(stream)
        if last is None:
            if stamp + NEW_STREAM_WINDOW < self._signing.timestamp:
                return OLD_TIMESTAMP
        elif stamp <= last:
            return OLD_TIMESTAMP
        self.streams[stream] = stamp
        self._signing.timestamp = min(max(self._signing.timestamp, stamp), MAX_TIMESTAMP)
        self._dirty = True
        return ""

    def follow_wall_clock(self) -> None:
        """Bring our timestamp up to the wall clock (called about once a second)."""
        now = signing_timestamp_now(self._wall)
        if now > self._signing.timestamp:
            self._signing.timestamp = min(now, MAX_TIMESTAMP)
            self._dirty = True

    def save(self, force: bool = False) -> bool:
        """Write the state file if anything changed (``force``: always). True if written.

        Raises:
            OSError: the file cannot be written (the previous file is left as it was).
        """
        if self._path is None or not (self._dirty or force):
            return False
        doc = {"version": 1, "timestamp": self._signing.timestamp,
               "streams": [[*k, v] for k, v in sorted(self.streams.items())]}
        fd, tmp = tempfile.mkstemp(prefix=self._path.name + ".", suffix=".tmp",
                                   dir=self._path.parent)  # mode 600, a name of its own
        try:
            try:
                os.write(fd, json.dumps(doc).encode())
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self._path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        self._dirty = False
        return True

    def _load(self) -> int:
        """Read the state file (streams into ``self.streams``); returns the stored timestamp."""
        if self._path is None or not self._path.exists():
            return 0
        try:
            doc = json.loads(self._path.read_text())
            own = int(doc["timestamp"])
            for link_id, sysid, compid, stamp in doc["streams"]:
                self.streams[(int(link_id), int(sysid), int(compid))] = int(stamp)
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ConfigError(
                f"the signing state file {self._path} is unreadable or corrupt ({err}); "
                "restore it, or delete it if no recorded frame of an earlier run may be "
                "replayed to this robot") from err
        return own
