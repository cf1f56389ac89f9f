"""MAVLink 2 link to a ground station: heartbeat, status, parameters, arm/disarm, signing.

:class:`MavlinkLink` runs on its own thread over one UDP socket (pymavlink's MAVLink 2 codec,
``common`` dialect, without ``mavutil``, so nothing depends on environment variables):

* ``HEARTBEAT`` as a ground rover (``MAV_TYPE_GROUND_ROVER``, ``MAV_AUTOPILOT_GENERIC``) at
  ``heartbeat_hz`` (1 Hz); ``base_mode`` carries ``MAV_MODE_FLAG_SAFETY_ARMED`` when armed,
  ``system_status`` is STANDBY (disarmed), ACTIVE (armed), EMERGENCY (e-stop latched).
* ``SYS_STATUS`` at 1 Hz (``load`` = loop compute / period, ``errors_comm`` = rejected
  messages, ``errors_count1`` = deadline overruns), ``NAMED_VALUE_FLOAT`` for the loop's and
  the learner's figures (``figures()`` callable, polled at 1 Hz), ``STATUSTEXT`` for state
  changes and faults (:meth:`statustext`, from any thread, bounded queue).
* A read-only parameter list (``PARAM_REQUEST_LIST`` / ``PARAM_REQUEST_READ`` answered with
  ``PARAM_VALUE``; ``PARAM_SET`` is answered with the unchanged value: edit the config file).
* ``COMMAND_LONG`` ``MAV_CMD_COMPONENT_ARM_DISARM``: param1 = 1 arms (refused while the e-stop
  is latched), 0 disarms, 0 with param2 = 21196 (forced disarm) latches the e-stop. Every
  command addressed to us (or broadcast) is answered with ``COMMAND_ACK``; unknown commands
  get ``MAV_RESULT_UNSUPPORTED``.
* Signing (MAVLink 2): the secret key is ``sha256(passphrase)`` of the passphrase in
  ``key_file`` (the same derivation as MAVProxy's ``signing setup PASSPHRASE``). Every
  outgoing message is signed. Incoming messages that are unsigned, badly signed or replayed
  (timestamp not newer than the last one of that stream: pymavlink's check) are rejected
  and counted; a rejected command gets ``MAV_RESULT_DENIED`` and changes nothing, a rejected
  heartbeat does not feed the ground-station watchdog.
* ``udpin:HOST:PORT`` (default ``127.0.0.1:14550``): listen, answer whoever sent last;
  ``udpout:HOST:PORT``: send to a ground station that listens.
"""

from __future__ import annotations

import collections
import hashlib
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mav2

from hal.errors import ConfigError

FORCE_DISARM_MAGIC = 21196
SIGNING_EPOCH_S = 1420070400  # MAVLink signing timestamps count 10 us units since 2015-01-01


@dataclass(frozen=True, slots=True)
class TelemetryConfig:
    """Config of :class:`MavlinkLink`.

    Attributes:
        enabled: run the link at all.
        url: ``udpin:HOST:PORT`` (listen) or ``udpout:HOST:PORT`` (send to a listening GCS).
        key_file: file holding the signing passphrase ("" = no signing).
        require_signing: refuse to start without a key (set it on the robot).
        system_id, component_id: our MAVLink ids.
        heartbeat_hz: heartbeat and status rate.
    """

    enabled: bool = False
    url: str = "udpin:127.0.0.1:14550"
    key_file: str = ""
    require_signing: bool = True
    system_id: int = 1
    component_id: int = 1
    heartbeat_hz: float = 1.0

    def __post_init__(self) -> None:
        parse_url(self.url)
        if not 1 <= self.system_id <= 255 or not 0 <= self.component_id <= 255:
            raise ValueError("system_id must be in 1..255 and component_id in 0..255")
        if not (math.isfinite(self.heartbeat_hz) and 0.2 <= self.heartbeat_hz <= 50):
            raise ValueError(f"heartbeat_hz must be in [0.2, 50], got {self.heartbeat_hz}")
        if self.enabled and self.require_signing and not self.key_file:
            raise ValueError("key_file is required when require_signing = true; put a "
                             "passphrase in a file (chmod 600) and name it here")


def parse_url(url: str) -> tuple[str, str, int]:
    """``"udpin:127.0.0.1:14550"`` -> ``("udpin", "127.0.0.1", 14550)``; ValueError if bad."""
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind not in ("udpin", "udpout") or not host or not port.isdigit():
        raise ValueError(f"url must look like udpin:127.0.0.1:14550 or udpout:HOST:PORT, "
                         f"got {url!r}")
    if not 0 <= int(port) <= 65535:
        raise ValueError(f"port out of range in {url!r}")
    return kind, host, int(port)


def load_key(path: str | Path) -> bytes:
    """The 32-byte signing key: ``sha256`` of the passphrase in ``path`` (stripped).

    Raises:
        ConfigError: the file is missing or empty.
    """
    path = Path(path)
    try:
        text = path.read_text().strip()
    except OSError as err:
        raise ConfigError(f"telemetry.key_file {path} cannot be read ({err.strerror}); "
                          "create it with a passphrase") from err
    if not text:
        raise ConfigError(f"telemetry.key_file {path} is empty; write a passphrase into it")
    return hashlib.sha256(text.encode()).digest()


def signing_timestamp_now() -> int:
    """A MAVLink signing timestamp for now (10 us units since 2015-01-01)."""
    return int((max(time.time(), SIGNING_EPOCH_S) - SIGNING_EPOCH_S) * 100_000)


class _Writer:
    """The file-like object pymavlink writes packed messages to."""

    def __init__(self, link: MavlinkLink) -> None:
        self._link = link

    def write(self, buf: bytes) -> None:
        self._link._sendto(bytes(buf))


class MavlinkLink:
    """The MAVLink link (see the module docstring).

    Args:
        config: :class:`TelemetryConfig`.
        safety: the :class:`robot.safety.SafetyMonitor` commands act on.
        clock_ns: the loop's clock (ground-station heartbeats are stamped with it).
        figures: returns ``{name: value}`` to send as NAMED_VALUE_FLOAT (names cut to 10).
        params: ``{NAME: value}``, the read-only parameter list (names up to 16 chars).
    """

    def __init__(self, config: TelemetryConfig, safety, clock_ns: Callable[[], int],
                 figures: Callable[[], dict[str, float]] | None = None,
                 params: dict[str, float] | None = None, queue_size: int = 64) -> None:
        self.config, self.safety, self._clock_ns = config, safety, clock_ns
        self._figures = figures or (lambda: {})
        self.params = {k[:16]: float(v) for k, v in (params or {}).items()}
        self._key = load_key(config.key_file) if config.key_file else None
        self.mav = mav2.MAVLink(_Writer(self), config.system_id, config.component_id)
        if self._key is not None:
            self.mav.signing.secret_key = self._key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = signing_timestamp_now()
            # Let every message through the parser and decide here (and count) on _signed.
            self.mav.signing.allow_unsigned_callback = lambda _mav, _msgid: True
        self._texts: collections.deque = collections.deque(maxlen=queue_size)
        self._status: collections.deque = collections.deque(maxlen=queue_size)
        self._lock = threading.Lock()
        self.dropped = 0
        self.rejected_unsigned = 0
        self.rejected_bad_signature = 0
        self.commands_accepted = 0
        self.commands_denied = 0
        self.gcs_heartbeats = 0
        self._gcs_ns: int | None = None
        self._peer: tuple[str, int] | None = None
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._send_lock = threading.Lock()
        self.latest_status: dict = {}

    # ---- used by the loop (any thread, never blocks) --------------------------------------
    def gcs_heartbeat_ns(self) -> int | None:
        """When the last accepted ground-station heartbeat arrived, on the loop's clock."""
        return self._gcs_ns

    def publish(self, status: dict) -> None:
        """Hand the loop's latest status over (bounded; oldest dropped and counted)."""
        with self._lock:
            if len(self._status) == self._status.maxlen:
                self.dropped += 1
            self._status.append(status)

    def statustext(self, text: str, severity: int = 6) -> None:
        """Queue a STATUSTEXT (severity: MAV_SEVERITY, 0 emergency .. 7 debug)."""
        with self._lock:
            if len(self._texts) == self._texts.maxlen:
                self.dropped += 1
            self._texts.append((int(severity), str(text)))

    # ---- lifecycle ----------------------------------------------------------------------------
    def start(self) -> MavlinkLink:
        kind, host, port = parse_url(self.config.url)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if kind == "udpin":
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind((host, port))
            else:
                self._peer = (host, port)
        except OSError as err:
            sock.close()
            raise ConfigError(f"telemetry.url {self.config.url}: cannot listen there "
                              f"({err.strerror}); choose another port") from err
        sock.setblocking(False)
        self._sock = sock
        self._thread = threading.Thread(target=self._run, name="mavlink", daemon=True)
        self._thread.start()
        return self

    @property
    def local_address(self) -> tuple[str, int]:
        assert self._sock is not None
        return self._sock.getsockname()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> MavlinkLink:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- the thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.config.heartbeat_hz
        next_beat = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                next_beat += period
                if next_beat < now:
                    next_beat = now + period
                self._send_periodic()
            self._drain_queues()
            timeout = max(0.0, min(0.05, next_beat - time.monotonic()))
            try:
                ready, _, _ = select.select([self._sock], [], [], timeout)
            except (OSError, ValueError):
                return
            if ready:
                self._receive()

    def _sendto(self, buf: bytes) -> None:
        if self._sock is None or self._peer is None:
            return
        try:
            self._sock.sendto(buf, self._peer)
        except OSError:
            pass  # a GCS that went away; the heartbeat watchdog on its side notices

    def _receive(self) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if parse_url(self.config.url)[0] == "udpin":
                self._peer = addr
            try:
                msgs = self.mav.parse_buffer(data) or []
            except mav2.MAVError:
                continue
            for msg in msgs:
                self._handle(msg)

    def _authentic(self, msg) -> bool:
        if self._key is None:
            return True
        if msg.get_signed():
            return True
        if msg._header.incompat_flags & mav2.MAVLINK_IFLAG_SIGNED:
            self.rejected_bad_signature += 1
        else:
            self.rejected_unsigned += 1
        return False

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        ok = self._authentic(msg)
        if kind == "COMMAND_LONG":
            self._on_command(msg, ok)
        elif kind == "COMMAND_INT":
            if self._for_us(msg):
                self._ack(msg, mav2.MAV_RESULT_DENIED if not ok else mav2.MAV_RESULT_UNSUPPORTED)
        elif not ok:
            return
        elif kind == "HEARTBEAT" and msg.type == mav2.MAV_TYPE_GCS:
            self._gcs_ns = self._clock_ns()
            self.gcs_heartbeats += 1
        elif kind == "PARAM_REQUEST_LIST" and self._for_us(msg):
            for i, name in enumerate(self.params):
                self._param_value(name, i)
        elif kind == "PARAM_REQUEST_READ" and self._for_us(msg):
            names = list(self.params)
            name = msg.param_id if msg.param_index < 0 else (
                names[msg.param_index] if msg.param_index < len(names) else None)
            if name in self.params:
                self._param_value(name, names.index(name))
        elif kind == "PARAM_SET" and self._for_us(msg):
            if msg.param_id in self.params:
                self._param_value(msg.param_id, list(self.params).index(msg.param_id))
                self._text_now(4, "parameters are read-only: edit the config file")

    def _for_us(self, msg) -> bool:
        return msg.target_system in (0, self.config.system_id)

    def _on_command(self, msg, authentic: bool) -> None:
        if not self._for_us(msg):
            return
        if not authentic:
            self.commands_denied += 1
            self._ack(msg, mav2.MAV_RESULT_DENIED)
            return
        if msg.command != mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            self._ack(msg, mav2.MAV_RESULT_UNSUPPORTED)
            return
        if msg.param1 >= 0.5:
            accepted, why = self.safety.arm()
            result = mav2.MAV_RESULT_ACCEPTED if accepted else mav2.MAV_RESULT_DENIED
            self._text_now(6 if accepted else 4, why if accepted else f"arm refused: {why}")
        elif int(round(msg.param2)) == FORCE_DISARM_MAGIC:
            self.safety.estop("forced disarm from the ground station")
            result = mav2.MAV_RESULT_ACCEPTED
            self._text_now(2, "E-STOP latched (forced disarm); local reset needed")
        else:
            self.safety.disarm()
            result = mav2.MAV_RESULT_ACCEPTED
            self._text_now(6, "disarmed")
        if result == mav2.MAV_RESULT_ACCEPTED:
            self.commands_accepted += 1
        else:
            self.commands_denied += 1
        self._ack(msg, result)
        self._heartbeat()  # the new arm state at once, not up to a second later

    def _ack(self, msg, result: int) -> None:
        with self._send_lock:
            self.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(),
                                      msg.get_srcComponent())

    def _param_value(self, name: str, index: int) -> None:
        with self._send_lock:
            self.mav.param_value_send(name.encode(), self.params[name],
                                      mav2.MAV_PARAM_TYPE_REAL32, len(self.params), index)

    def _text_now(self, severity: int, text: str) -> None:
        with self._send_lock:
            self.mav.statustext_send(severity, text.encode()[:50])

    def _heartbeat(self) -> None:
        s = self.safety
        base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if s.armed:
            base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED
        if s.estop_latched:
            state = mav2.MAV_STATE_EMERGENCY
        elif s.armed:
            state = mav2.MAV_STATE_ACTIVE
        else:
            state = mav2.MAV_STATE_STANDBY
        with self._send_lock:
            self.mav.heartbeat_send(mav2.MAV_TYPE_GROUND_ROVER, mav2.MAV_AUTOPILOT_GENERIC,
                                    base, 0, state)

    def _send_periodic(self) -> None:
        self._heartbeat()
        try:
            figures = dict(self._figures())
        except Exception:  # figures are best effort; the heartbeat is not
            figures = {}
        with self._lock:
            status = dict(self.latest_status)
        figures.update({k: v for k, v in status.items() if isinstance(v, (int, float))})
        load = figures.get("load", 0.0)
        sensors = mav2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        healthy = sensors if not status.get("stopped", False) or not self.safety.armed else 0
        rejected = self.rejected_unsigned + self.rejected_bad_signature
        with self._send_lock:
            self.mav.sys_status_send(sensors, sensors, healthy,
                                     int(max(0, min(1000, load * 1000))), 65535, -1, -1, 0,
                                     min(rejected, 65535),
                                     min(int(figures.get("overruns", 0)), 65535), 0, 0, 0)
            boot_ms = int(time.monotonic() * 1000) & 0xFFFFFFFF
            for name, value in figures.items():
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    continue
                if math.isfinite(value):
                    self.mav.named_value_float_send(boot_ms, name[:10].encode(), float(value))

    def _drain_queues(self) -> None:
        with self._lock:
            texts = list(self._texts)
            self._texts.clear()
            if self._status:
                self.latest_status = self._status[-1]
                self._status.clear()
        for severity, text in texts:
            self._text_now(severity, text)
