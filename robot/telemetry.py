"""MAVLink 2 link to a ground station: heartbeat, status, parameters, arm/disarm, signing.

:class:`MavlinkLink` runs on its own thread over one UDP socket (pymavlink's MAVLink 2 codec,
``common`` dialect, without ``mavutil``, so nothing depends on environment variables):

* ``HEARTBEAT`` as a ground rover (``MAV_TYPE_GROUND_ROVER``, ``MAV_AUTOPILOT_GENERIC``) at
  ``heartbeat_hz`` (1 Hz); ``base_mode`` carries ``MAV_MODE_FLAG_SAFETY_ARMED`` when armed,
  ``system_status`` is STANDBY (disarmed), ACTIVE (armed), EMERGENCY (e-stop latched).
* ``SYS_STATUS`` at 1 Hz (``load`` = loop compute / period, ``errors_comm`` = refused frames,
  ``errors_count1`` = deadline overruns), ``NAMED_VALUE_FLOAT`` for the loop's and the
  learner's figures (``figures()`` callable, polled at 1 Hz), ``NAMED_VALUE_INT`` for the
  refused frames per cause (:data:`COUNTER_NAMES`) and the link's restarts, ``STATUSTEXT``
  for state changes and faults (:meth:`statustext`, from any thread, bounded queue).
* A read-only parameter list (``PARAM_REQUEST_LIST`` / ``PARAM_REQUEST_READ`` answered with
  ``PARAM_VALUE``; ``PARAM_SET`` is answered with the unchanged value: edit the config file).
* ``COMMAND_LONG`` ``MAV_CMD_COMPONENT_ARM_DISARM``: param1 = 1 arms (refused while the e-stop
  is latched), 0 disarms, 0 with param2 = 21196 (forced disarm) latches the e-stop. A param1
  other than 0 or 1, or a non-finite param1/param2, gets ``MAV_RESULT_DENIED`` and a counted
  ``bad_param`` refusal. Every authentic command addressed to us (or broadcast) is answered
  with ``COMMAND_ACK``; unknown commands get ``MAV_RESULT_UNSUPPORTED``.
* Each datagram is parsed on its own (:func:`robot.mavlink_wire.parse_datagram`): junk costs
  only itself and is counted as ``malformed``.
* Signing (with a ``key_file``): every outgoing message is signed; incoming frames are checked
  by :class:`robot.mavlink_wire.SigningState` (the specification's rules, timestamps kept in
  a state file beside the key). A frame that is unsigned, badly signed or not newer than its
  stream's last one is refused and counted, changes nothing and gets no answer at all.
  Replies and telemetry go to the address of the last station that sent a frame that
  verified; before one has, only to the configured ``udpout`` address.
* ``udpout:HOST:PORT`` (default ``127.0.0.1:14550``): like an autopilot, send the heartbeat to
  a ground station listening there (``mavproxy.py --master=udp:127.0.0.1:14550``) from an
  ephemeral port. ``udpin:HOST:PORT``: listen there (without ``SO_REUSEADDR``: a port in use
  is an error at start-up, and no other socket can share it later).
* Supervision: an unexpected exception in the link's thread disarms (the loop stops the
  motors within one cycle), is reported in ``STATUSTEXT`` and to ``log``, and the link starts
  serving again on the same socket (after 0.1 s, doubling up to 2 s while it keeps failing).
* Sharing the process with the control loop: given the loop, the link handles datagrams only
  between its cycles and not just before a deadline (a flood then takes neither the GIL nor
  a CPU from a cycle), reads them in batches (up to 64) and stores the signing state once
  per batch that holds an ARM_DISARM, before any of them acts.
"""

from __future__ import annotations

import collections
import errno
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav2

from hal.errors import ConfigError
from robot.mavlink_wire import (
    SigningState,
    load_key,
    parse_datagram,
    signing_timestamp_now,
    state_path_for,
)

FORCE_DISARM_MAGIC = 21196
#: causes of a refused frame -> the NAMED_VALUE_INT name that carries its count
COUNTER_NAMES = {"unsigned": "rej_unsign", "bad_signature": "rej_badsig",
                 "old_timestamp": "rej_oldts", "bad_param": "rej_param",
                 "malformed": "rej_malfor"}
#: datagrams handled before the thread looks at its heartbeat schedule again
RECEIVE_BATCH = 64
RECEIVE_BUFFER_BYTES = 1 << 20
#: the longest the link waits for the loop to finish a cycle before it goes on anyway, s
MAX_DEFER_S = 0.01
REJECTION_LOG_INTERVAL_S = 10.0

__all__ = ["COUNTER_NAMES", "MavlinkLink", "TelemetryConfig", "load_key", "parse_url",
           "signing_timestamp_now"]


@dataclass(frozen=True, slots=True)
class TelemetryConfig:
    """Config of :class:`MavlinkLink`.

    Attributes:
        enabled: run the link at all.
        url: ``udpout:HOST:PORT`` (send to a listening ground station, the default) or
            ``udpin:HOST:PORT`` (listen there).
        key_file: file holding the signing passphrase ("" = no signing); mode 600. The
            signing state is kept beside it in ``KEY.state``.
        require_signing: refuse to start without a key (set it on the robot).
        system_id, component_id: our MAVLink ids.
        heartbeat_hz: heartbeat and status rate.
    """

    enabled: bool = False
    url: str = "udpout:127.0.0.1:14550"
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
                             "passphrase in a file (chmod 600) and name it here or pass "
                             "--key-file FILE")


def _acts(msg) -> bool:
    """Whether a verified message may change the arm state (its stream must be stored first)."""
    return (msg.get_type() == "COMMAND_LONG"
            and msg.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM)


def parse_url(url: str) -> tuple[str, str, int]:
    """``"udpin:127.0.0.1:14550"`` -> ``("udpin", "127.0.0.1", 14550)``; ValueError if bad."""
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind not in ("udpin", "udpout") or not host or not port.isdigit():
        raise ValueError(f"url must look like udpout:127.0.0.1:14550 or udpin:HOST:PORT, "
                         f"got {url!r}")
    if not 0 <= int(port) <= 65535:
        raise ValueError(f"port out of range in {url!r}")
    return kind, host, int(port)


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
        queue_size: bound of the status and STATUSTEXT queues.
        log: where faults and refusals are reported (the run's log; default: nowhere).
        wall: the wall clock, s since 1970 (signing timestamps follow it).
        loop: the :class:`robot.loop.ControlLoop` whose cycles the link keeps clear of (its
            ``idle`` window, :class:`robot.timing.IdleWindow`): the link works only while the
            loop sleeps and not in the window's margin before the next deadline, so that a
            flood of datagrams does not take the GIL or a CPU from a cycle. It waits at most
            ``MAX_DEFER_S`` at a time: a loop that hangs does not silence it. None: no
            waiting.

    Raises:
        ConfigError: a bad key file or signing state file (see :func:`load_key`).
    """

    def __init__(self, config: TelemetryConfig, safety, clock_ns: Callable[[], int],
                 figures: Callable[[], dict[str, float]] | None = None,
                 params: dict[str, float] | None = None, queue_size: int = 64,
                 log: Callable[[str], None] | None = None,
                 wall: Callable[[], float] = time.time,
                 loop=None) -> None:
        self.config, self.safety, self._clock_ns = config, safety, clock_ns
        self._figures = figures or (lambda: {})
        self._log = log or (lambda _line: None)
        self._loop = loop
        self.params = {k[:16]: float(v) for k, v in (params or {}).items()}
        self.kind, host, port = parse_url(config.url)
        self._target = (host, port) if self.kind == "udpout" else None
        self.mav = mav2.MAVLink(_Writer(self), config.system_id, config.component_id)
        self._decoder = mav2.MAVLink(None)  # decode only: CRC and payload, no signing key
        self.signing: SigningState | None = None
        if config.key_file:
            self.signing = SigningState(load_key(config.key_file), self.mav.signing,
                                        state_path_for(config.key_file), wall)
        self._texts: collections.deque = collections.deque(maxlen=queue_size)
        self._status: collections.deque = collections.deque(maxlen=queue_size)
        self._lock = threading.Lock()
        self.dropped = 0
        self.rejected = dict.fromkeys(COUNTER_NAMES, 0)
        self.datagrams = 0
        self.commands_accepted = 0
        self.commands_denied = 0
        self.gcs_heartbeats = 0
        self.faults = 0
        self.last_fault = ""
        self._logged_rejections: dict[str, tuple[float, int]] = {}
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

    @property
    def peer(self) -> tuple[str, int] | None:
        """Where replies and telemetry go now (None: nobody yet)."""
        return self._peer or self._target

    @property
    def alive(self) -> bool:
        """The link's thread is running."""
        return self._thread is not None and self._thread.is_alive()

    # ---- lifecycle ----------------------------------------------------------------------------
    def start(self) -> MavlinkLink:
        """Open the socket and start the thread.

        Raises:
            ConfigError: the ``udpin`` port is in use or cannot be bound (one line).
        """
        host, port = parse_url(self.config.url)[1:]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.kind == "udpin":
                sock.bind((host, port))  # no SO_REUSEADDR: this socket alone owns the port
            else:
                sock.bind(("127.0.0.1" if host.startswith("127.") else "", 0))
        except OSError as err:
            sock.close()
            if err.errno == errno.EADDRINUSE:
                raise ConfigError(f"telemetry.url {self.config.url}: port {port} is already in "
                                  "use (another soccerbot run or ground station?); stop it or "
                                  "choose another port") from err
            raise ConfigError(f"telemetry.url {self.config.url}: cannot listen there "
                              f"({err.strerror}); choose another address") from err
        try:  # room for ~1,000 datagrams while the loop computes (capped by net.core.rmem_max)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        except OSError:
            pass
        sock.setblocking(False)
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="mavlink", daemon=True)
        self._thread.start()
        return self

    @property
    def local_address(self) -> tuple[str, int]:
        assert self._sock is not None
        return self._sock.getsockname()

    def close(self) -> None:
        """Stop the thread, store the signing state, close the socket. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.signing is not None:
            try:
                self.signing.save()
            except OSError as err:
                self._log(f"MAVLink: the signing state could not be stored ({err.strerror})")
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> MavlinkLink:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- the thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        """Serve; after an unexpected exception stop the motors, report it and serve again."""
        backoff = 0.1
        while not self._stop.is_set():
            started = time.monotonic()
            try:
                self._serve()
                return
            except Exception as err:  # noqa: BLE001 - the supervisor: any bug, same response
                if self._stop.is_set():
                    return
                self._on_fault(err)
            backoff = 0.1 if time.monotonic() - started > 10.0 else min(2 * backoff, 2.0)
            self._stop.wait(backoff)

    def _on_fault(self, err: Exception) -> None:
        self.faults += 1
        self.last_fault = f"{type(err).__name__}: {err}"
        self.safety.disarm()
        self._log(f"MAVLink link fault ({self.last_fault}); disarmed (motors stop), "
                  "link restarting")
        self.statustext(f"link fault {type(err).__name__}: disarmed, restarted", 2)

    def _serve(self) -> None:
        period = 1.0 / self.config.heartbeat_hz
        next_beat = time.monotonic()
        while not self._stop.is_set():
            self._defer_to_loop(time.monotonic() + MAX_DEFER_S)
            now = time.monotonic()
            if now >= next_beat:
                next_beat += period
                if next_beat < now:
                    next_beat = now + period
                self._send_periodic()
            self._drain_queues()
            timeout = max(0.0, min(0.05, next_beat - time.monotonic(), self._until_guard_s()))
            sock = self._sock
            if sock is None:
                return
            try:
                ready, _, _ = select.select([sock], [], [], timeout)
            except (OSError, ValueError):
                return  # closed under us: close() is running
            if ready:
                self._receive(sock)

    def _sendto(self, buf: bytes) -> None:
        peer = self.peer
        if self._sock is None or peer is None:
            return
        try:
            self._sock.sendto(buf, peer)
        except OSError:
            pass  # a GCS that went away; the heartbeat watchdog on its side notices

    def _receive(self, sock: socket.socket) -> None:
        """Read a batch of datagrams, check them all, store the signing state once if a
        command among them will act (one fsync per batch, not per command), then handle."""
        accepted: list[tuple[object, tuple[str, int]]] = []
        deadline = time.monotonic() + MAX_DEFER_S
        for _ in range(RECEIVE_BATCH):
            try:
                data, addr = sock.recvfrom(65535)
            except OSError:
                break  # EAGAIN: drained (or an ICMP error report: nothing to read)
            self._defer_to_loop(deadline)
            accepted.extend(self._accept(data, addr))
        stored = True
        if self.signing is not None and any(_acts(msg) for msg, _ in accepted):
            stored = self._commit_signing()
        for msg, addr in accepted:
            if self.signing is not None or self.kind == "udpin":
                self._peer = addr  # with a key: the last station that proved it holds it
            self._handle(msg, addr, stored)

    def _until_guard_s(self) -> float:
        """Seconds the link may work before the loop's next cycle (inf: no loop, or a loop
        that does not pace its helpers)."""
        return math.inf if self._loop is None else self._loop.idle.left()

    def _defer_to_loop(self, deadline: float) -> None:
        """Wait while the control loop computes or is about to, not past ``deadline``."""
        left = deadline - time.monotonic()
        if self._loop is not None and left > 0:
            self._loop.idle.wait(left)

    def _accept(self, data: bytes, addr: tuple[str, int]) -> list:
        """The frames of one datagram that may act, ``[(msg, addr)]``; the rest counted."""
        self.datagrams += 1
        frames, junk = parse_datagram(self._decoder, data)
        if junk or not data:
            self._reject("malformed", addr)
        out = []
        for frame in frames:
            if self.signing is not None:
                verdict = self.signing.verify(frame)
                if verdict:
                    self._reject(verdict, addr)
                    continue
            out.append((frame.msg, addr))
        return out

    def _reject(self, cause: str, addr: tuple[str, int]) -> None:
        """Count a refused frame; tell the log now and then (never the sender)."""
        self.rejected[cause] += 1
        now = time.monotonic()
        last_t, last_n = self._logged_rejections.get(cause, (-math.inf, 0))
        if now - last_t >= REJECTION_LOG_INTERVAL_S:
            n = self.rejected[cause]
            self._logged_rejections[cause] = (now, n)
            self._log(f"MAVLink: refused {n - last_n} frame(s) ({cause.replace('_', ' ')}), "
                      f"the last from {addr[0]}:{addr[1]}")

    def _handle(self, msg, addr: tuple[str, int], stored: bool = True) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            if self._for_us(msg):
                self._on_command(msg, addr, stored)
        elif kind == "COMMAND_INT":
            if self._for_us(msg):
                self._ack(msg, mav2.MAV_RESULT_UNSUPPORTED)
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

    def _on_command(self, msg, addr: tuple[str, int], stored: bool) -> None:
        if msg.command != mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            self._ack(msg, mav2.MAV_RESULT_UNSUPPORTED)
            return
        p1, p2 = msg.param1, msg.param2
        if not (math.isfinite(p1) and math.isfinite(p2)) or p1 not in (0.0, 1.0):
            self._reject("bad_param", addr)
            self.commands_denied += 1
            self._ack(msg, mav2.MAV_RESULT_DENIED)
            self._text_now(4, "ARM_DISARM refused: param1 0|1, params finite")
            return
        if not stored:  # the signing state could not be stored: it could be replayed
            self.commands_denied += 1
            self._ack(msg, mav2.MAV_RESULT_FAILED)
            return
        if p1 == 1.0:
            accepted, why = self.safety.arm()
            result = mav2.MAV_RESULT_ACCEPTED if accepted else mav2.MAV_RESULT_DENIED
            self._text_now(6 if accepted else 4, why if accepted else f"arm refused: {why}")
        elif round(p2) == FORCE_DISARM_MAGIC:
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

    def _commit_signing(self) -> bool:
        """Store the signing state before a command acts, so its frame cannot be replayed
        after a restart. False (and reported) if it cannot be stored."""
        try:
            self.signing.save()
            return True
        except OSError as err:
            self._log(f"MAVLink: command refused, the signing state cannot be stored "
                      f"({err.strerror})")
            self._text_now(3, "command refused: signing state not stored")
            return False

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
        if self.signing is not None:
            self.signing.follow_wall_clock()
            try:
                self.signing.save()
            except OSError:
                pass  # tried again next second; a command is refused until it works
        self._heartbeat()
        try:
            figures = dict(self._figures())
        except Exception:  # noqa: BLE001 - figures are best effort; the heartbeat is not
            figures = {}
        with self._lock:
            status = dict(self.latest_status)
        figures.update({k: v for k, v in status.items() if isinstance(v, (int, float))})
        load = figures.get("load", 0.0)
        load = load if math.isfinite(load) else 0.0
        sensors = mav2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        healthy = sensors if not status.get("stopped", False) or not self.safety.armed else 0
        overruns = figures.get("overruns", 0)
        overruns = int(overruns) if math.isfinite(overruns) else 0
        boot_ms = int(time.monotonic() * 1000) & 0xFFFFFFFF
        with self._send_lock:
            self.mav.sys_status_send(sensors, sensors, healthy,
                                     int(max(0, min(1000, load * 1000))), 65535, -1, -1, 0,
                                     min(sum(self.rejected.values()), 65535),
                                     min(max(overruns, 0), 65535), 0, 0, 0)
            for name, value in figures.items():
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    continue
                if math.isfinite(value):
                    self.mav.named_value_float_send(boot_ms, name[:10].encode(), float(value))
            counters = {COUNTER_NAMES[c]: n for c, n in self.rejected.items()}
            counters["link_rst"] = self.faults
            for name, value in counters.items():
                self.mav.named_value_int_send(boot_ms, name.encode(), min(value, 2**31 - 1))

    def _drain_queues(self) -> None:
        with self._lock:
            texts = list(self._texts)
            self._texts.clear()
            if self._status:
                self.latest_status = self._status[-1]
                self._status.clear()
        for severity, text in texts:
            self._text_now(severity, text)
