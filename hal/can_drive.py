"""``CanDrive``: the 4-wheel-steering drive on 8 motor-controller axes on a CAN bus.

Mapping (:data:`hal.types.MODULE_NAMES` order): module ``i`` has a drive axis
``drive_node_ids[i]`` in velocity control and a steering axis ``steer_node_ids[i]`` in position
control. On the wire (see :mod:`hal.can_protocol`):

* drive axis velocity, turns/s = rim speed / (2 pi ``wheel_radius_m``) x ``drive_gear_ratio``;
* steering axis position, turns = steering angle / (2 pi) x ``steer_gear_ratio``.

Both gear ratios default to 1: the motor controller's encoder measures the wheel / the steering
axis itself. Change them for a geared motor-side encoder.

Lifecycle: ``configure`` opens the bus (acceptance filters pass our node ids only) and waits
for a heartbeat from every node (:class:`~hal.errors.DeviceTimeoutError` names the missing
ones); ``activate`` clears errors and puts every axis in closed loop, waiting until every
heartbeat says so; each ``write`` sends those of the 8 set-points that changed, and any not
sent for ``setpoint_keepalive_s`` (the nodes' watchdog needs them); ``read`` returns the latest
encoder estimates with their reception stamps; ``deactivate`` sets every axis IDLE; ``close``
shuts the bus down.

Faults: a node silent for longer than ``heartbeat_timeout_s``, a node that leaves closed loop
or reports an error while active, or a failed send latch a drive fault: every healthy drive
axis is commanded to zero speed at once, :meth:`read` lists the fault in
``DriveState.faults`` naming the node, and further non-stop ``write``\\ s raise
:class:`~hal.errors.DriveFaultError` until ``deactivate()`` + ``activate()``. Malformed frames
are never raised: they are counted in :attr:`CanDrive.stats` (``malformed_<reason>``).

Receiving runs on a thread of the drive's own (so a lost node is detected and the robot
stopped even if the control loop stalls); with ``receive_thread = false`` the bus is polled in
``read``/``write`` instead, for lock-step simulation (then pass ``clock`` and ``sleep`` that
advance simulated time).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import can
import numpy as np

from hal import can_protocol as cp
from hal.base import DriveBase
from hal.errors import DeviceTimeoutError, DriveFaultError, HalError
from hal.types import MODULE_NAMES, DriveCommand, DriveLimits, DriveState, WheelState
from spec.field import MODULE_STEER_LIMIT_RAD, WHEEL_RADIUS_M
from spec.kinematics import MODULE_SPEED_LIMIT_MPS

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class CanDriveConfig:
    """Config of :class:`CanDrive` (the ``[drive]`` table of a robot config).

    Attributes:
        interface: python-can interface (``"socketcan"``, ``"virtual"``, ``"remote"``, ...).
        channel: its channel (``"can0"``, a virtual channel name, ``"ws://host:port/"``).
        bitrate: bit/s. 1 Mbit/s: 8 axes at 100 Hz both ways are ~20 % bus load (at the
            ODrive default 250 kbit/s it would be ~80 %). SocketCAN takes it from ``ip link``.
        receive_own_messages: must stay false (the drive would read its own set-points).
        drive_node_ids, steer_node_ids: node ids per module, MODULE_NAMES order; all 8 unique.
        heartbeat_timeout_s: a node silent this long is lost (at most
            :attr:`MAX_HEARTBEAT_TIMEOUT_S`, 0.3 s: heartbeats are 10 Hz).
        configure_timeout_s: how long ``configure`` waits for every node's heartbeat.
        activate_timeout_s: how long ``activate`` waits for every axis to be in closed loop.
        send_timeout_s: how long one send may block before it counts as failed.
        setpoint_keepalive_s: an axis's set-point goes on the bus when it changes, and again
            when this long has passed since it was last sent (it feeds the nodes' set-point
            watchdog: keep it at most a third of that timeout, 0.2 s on the simulated nodes);
            0 sends every set-point on every write. A loop holds an action for several
            cycles, so most writes repeat the last one: at 30 Hz with decisions at 10 Hz,
            0.05 s sends about half the frames.
        receive_thread: receive on a thread of the drive's own (false: poll in read/write).
        max_speed_mps, max_steer_rad: limits the drive clips commands to.
        wheel_radius_m: wheel radius used for rim speed <-> turns/s.
        drive_gear_ratio: encoder turns per wheel turn.
        steer_gear_ratio: encoder turns per steering-axis turn.
        log_path: when set, every frame sent and received is recorded there (candump
            ``.log`` or ``.blf``, see :mod:`hal.can_logging`), from configure to close.
    """

    #: Longest heartbeat watchdog a config may set: a bus that stays silent longer than this
    #: while the robot moves must stop it (links to a simulator may allow more, see
    #: ``robot.sim_process.SimLinkDriveConfig``).
    MAX_HEARTBEAT_TIMEOUT_S: ClassVar[float] = 0.3

    interface: str = "virtual"
    channel: str = "soccerbot"
    bitrate: int = 1_000_000
    receive_own_messages: bool = False
    drive_node_ids: tuple[int, int, int, int] = cp.DEFAULT_DRIVE_NODE_IDS
    steer_node_ids: tuple[int, int, int, int] = cp.DEFAULT_STEER_NODE_IDS
    heartbeat_timeout_s: float = 0.25
    configure_timeout_s: float = 2.0
    activate_timeout_s: float = 1.0
    send_timeout_s: float = 0.005
    setpoint_keepalive_s: float = 0.05
    receive_thread: bool = True
    max_speed_mps: float = MODULE_SPEED_LIMIT_MPS
    max_steer_rad: float = MODULE_STEER_LIMIT_RAD
    wheel_radius_m: float = WHEEL_RADIUS_M
    drive_gear_ratio: float = 1.0
    steer_gear_ratio: float = 1.0
    log_path: str = ""

    def __post_init__(self) -> None:
        if not self.interface or not self.channel:
            raise ValueError("interface and channel must be set, e.g. interface = 'socketcan', "
                             "channel = 'can0'")
        if self.receive_own_messages:
            raise ValueError("receive_own_messages must be false: the drive would read its own "
                             "set-points back as feedback")
        if self.bitrate <= 0:
            raise ValueError(f"bitrate must be positive, got {self.bitrate}")
        ids = tuple(self.drive_node_ids) + tuple(self.steer_node_ids)
        if len(ids) != 8 or len(set(ids)) != 8:
            raise ValueError(f"drive_node_ids and steer_node_ids need 4 ids each, all 8 "
                             f"different; got {self.drive_node_ids} and {self.steer_node_ids}")
        if not all(0 <= n <= cp.MAX_NODE_ID for n in ids):
            raise ValueError(f"node ids must be in 0..{cp.MAX_NODE_ID}, got {ids}")
        if not 0 < self.heartbeat_timeout_s <= self.MAX_HEARTBEAT_TIMEOUT_S:
            raise ValueError(f"heartbeat_timeout_s must be in (0, {self.MAX_HEARTBEAT_TIMEOUT_S}] "
                             f"s, got {self.heartbeat_timeout_s}")
        for name in ("configure_timeout_s", "activate_timeout_s", "send_timeout_s",
                     "wheel_radius_m", "drive_gear_ratio", "steer_gear_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.setpoint_keepalive_s) and 0 <= self.setpoint_keepalive_s <= 0.1):
            raise ValueError(f"setpoint_keepalive_s must be in [0, 0.1] s (0 = send every "
                             f"write), got {self.setpoint_keepalive_s}")
        DriveLimits(self.max_speed_mps, self.max_steer_rad)  # validates

    def node_names(self) -> dict[int, str]:
        """Node id -> axis name (``"front_left_drive"``, ...)."""
        return cp.axis_names(self.drive_node_ids, self.steer_node_ids)

    def can_filters(self) -> list[dict]:
        """python-can acceptance filters passing every command of our 8 nodes only."""
        return [{"can_id": n << cp.COMMAND_BITS, "can_mask": cp.NODE_MASK, "extended": False}
                for n in sorted(self.node_names())]

    def open_bus(self) -> can.BusABC:
        """Open the configured bus with our filters.

        ``ignore_config=True``: python-can's environment variables (``CAN_INTERFACE``, ...) and
        config files (``~/.canrc``) are not read; this config is the whole truth.
        """
        try:
            return can.Bus(interface=self.interface, channel=self.channel, bitrate=self.bitrate,
                           receive_own_messages=False, can_filters=self.can_filters(),
                           ignore_config=True)
        except (can.CanError, OSError, ValueError, ImportError) as err:
            raise HalError(f"cannot open CAN bus interface={self.interface!r} "
                           f"channel={self.channel!r}: {err}. Check the interface is up "
                           f"(e.g. 'ip link set can0 up type can bitrate {self.bitrate}')") from err


class _Axis:
    __slots__ = ("node_id", "name", "hb_ns", "state", "error", "pos", "vel", "enc_ns",
                 "sent_ns", "hb_count", "enc_count", "setpoint", "fed_ns")

    def __init__(self, node_id: int, name: str) -> None:
        self.node_id, self.name = node_id, name
        self.hb_ns: int | None = None
        self.state = cp.AxisState.UNDEFINED
        self.error = 0
        self.pos = self.vel = 0.0
        self.enc_ns = 0
        self.sent_ns: int | None = None
        self.hb_count = self.enc_count = 0
        self.setpoint: float | None = None  # the last set-point sent (None: send the next)
        self.fed_ns = 0  # when it was sent


class CanDrive(DriveBase):
    """The drive on the CAN bus. See the module docstring for mapping, lifecycle and faults.

    Args:
        config: bus and mapping; default: the virtual bus ``"soccerbot"``, nodes 0..7.
        clock: integer-nanosecond clock for stamps and timeouts.
        sleep: how waiting passes time (seconds); in lock-step simulation it must advance the
            simulation.
        recorder: a :class:`hal.can_logging.CanRecorder` that gets every frame (the caller
            closes it); ``config.log_path`` makes the drive open and close one itself.
    """

    def __init__(self, config: CanDriveConfig | None = None,
                 clock: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep, recorder=None) -> None:
        self.config = config or CanDriveConfig()
        super().__init__(DriveLimits(self.config.max_speed_mps, self.config.max_steer_rad))
        self._clock, self._sleep = clock, sleep
        self._recorder = recorder
        self._own_recorder = None
        self._taps: tuple = ()
        self._gate = None
        names = self.config.node_names()
        self._drive = [_Axis(n, names[n]) for n in self.config.drive_node_ids]
        self._steer = [_Axis(n, names[n]) for n in self.config.steer_node_ids]
        self._axes = {a.node_id: a for a in self._drive + self._steer}
        self._ids = frozenset(self._axes)
        self._bus: can.BusABC | None = None
        self._lock = threading.RLock()
        self._tx_lock = threading.Lock()
        self._tx_count = 0
        self._stats: collections.Counter[str] = collections.Counter()
        self._latencies: collections.deque[int] = collections.deque(maxlen=1_000_000)
        self._faults: list[str] = []
        self._armed = False
        self._thread: threading.Thread | None = None
        self._stop_rx = threading.Event()
        self._to_turns_s = self.config.drive_gear_ratio / (TWO_PI * self.config.wheel_radius_m)
        self._to_steer_turns = self.config.steer_gear_ratio / TWO_PI

    # --- public extras ------------------------------------------------------------------
    @property
    def stats(self) -> dict[str, int]:
        """Counters: ``rx_frames``, ``tx_frames``, ``malformed_<reason>``, ``send_errors``, ..."""
        with self._lock:
            out = dict(self._stats)
        out["tx_frames"] = self._tx_count
        return out

    @property
    def bus(self) -> can.BusABC | None:
        return self._bus

    @property
    def rx_thread(self) -> threading.Thread | None:
        """The receive thread (``receive_thread = true``, between configure and close)."""
        return self._thread

    def pace_with(self, window) -> None:
        """Receive (Python work that takes the GIL) only inside ``window`` (``left() -> s``,
        ``wait(timeout_s, at_least_s) -> s``: the control loop's sleep,
        ``robot.timing.IdleWindow``), so the receive thread never interrupts the loop's
        compute. Frames wait in the bus's buffer meanwhile (a few ms, against the 250 ms node
        timeout); a cycle that computes for longer than 10 ms (an activation waiting for the
        nodes) does not hold the receiving up. ``None`` = receive at any time."""
        self._gate = window

    def tap(self, sink) -> None:
        """Also hand every frame sent and received to ``sink.record(frame, rx=bool)``
        (the control loop's recording, ``robot.record.CanFrameTap``). ``record`` runs on
        the thread that sends or receives: it must not block."""
        self._taps = (*self._taps, sink)

    def feedback_latencies_ns(self) -> np.ndarray:
        """Set-point -> next encoder estimate of the same axis, ns; returns and clears."""
        with self._lock:
            out = np.fromiter(self._latencies, dtype=np.int64, count=len(self._latencies))
            self._latencies.clear()
        return out

    def axis_summary(self) -> dict[str, dict]:
        """Per-axis name -> node id, state name, error names, heartbeat/estimate counts."""
        with self._lock:
            return {a.name: {"node_id": a.node_id, "state": _state_name(a.state),
                             "errors": cp.error_names(a.error), "heartbeats": a.hb_count,
                             "estimates": a.enc_count, "seen": a.hb_ns is not None}
                    for a in self._axes.values()}

    # --- lifecycle hooks ----------------------------------------------------------------
    def _configure(self) -> None:
        if self.config.log_path and self._own_recorder is None:
            from hal.can_logging import CanRecorder

            self._own_recorder = CanRecorder(self.config.log_path, channel=self.config.channel)
            self._recorder = self._own_recorder
        self._bus = self.config.open_bus()
        if self.config.receive_thread:
            self._stop_rx.clear()
            self._thread = threading.Thread(target=self._rx_loop, name="CanDrive-rx",
                                            daemon=True)
            self._thread.start()
        try:
            self._wait_for(lambda: [a for a in self._axes.values() if a.hb_ns is None],
                           self.config.configure_timeout_s, "configure", "no heartbeat from")
        except BaseException:
            self._shutdown()
            raise

    def _activate(self) -> None:
        with self._lock:
            self._faults.clear()
            start = self._clock()
            self._armed = False
        try:
            for a in self._drive:
                self._send_msg(cp.ClearErrors(a.node_id))
                self._send_msg(cp.SetControllerMode(a.node_id, cp.ControlMode.VELOCITY,
                                                    cp.InputMode.PASSTHROUGH))
                self._send_msg(cp.SetAxisState(a.node_id, cp.AxisState.CLOSED_LOOP_CONTROL))
            for a in self._steer:
                self._send_msg(cp.ClearErrors(a.node_id))
                self._send_msg(cp.SetControllerMode(a.node_id, cp.ControlMode.POSITION,
                                                    cp.InputMode.PASSTHROUGH))
                self._send_msg(cp.SetAxisState(a.node_id, cp.AxisState.CLOSED_LOOP_CONTROL))
            with self._lock:
                for a in self._axes.values():
                    a.state = cp.AxisState.UNDEFINED  # wait for a fresh heartbeat
                    a.setpoint = None
            held = DriveCommand.stop(tuple(self._measured_steers()))
            self._last_applied = held

            def not_closed() -> list[_Axis]:
                self._send_setpoints(held, force=True)  # feed the watchdogs while waiting
                return [a for a in self._axes.values()
                        if a.state != cp.AxisState.CLOSED_LOOP_CONTROL or a.hb_ns is None
                        or a.hb_ns < start]

            self._wait_for(not_closed, self.config.activate_timeout_s, "activate",
                           "not in closed loop:")
        except (can.CanError, HalError) as err:
            self._idle_all()
            if isinstance(err, HalError):
                raise
            raise DriveFaultError(f"activate failed sending on the CAN bus: {err}") from err
        with self._lock:
            self._armed = True

    def _deactivate(self) -> None:
        with self._lock:
            self._armed = False
        self._idle_all()
        self._last_applied = DriveCommand.stop(tuple(self._last_applied.steers()))

    def _close(self) -> None:
        self._shutdown()

    # --- cycle hooks --------------------------------------------------------------------
    def _write(self, applied: DriveCommand) -> None:
        if not self.config.receive_thread:
            self._poll()
        with self._lock:
            self._check_health(self._clock())
            faults = list(self._faults)
        is_stop = not np.any(applied.speeds())
        if faults:
            self._stop_axes()
            if is_stop:
                return
            raise DriveFaultError(f"CAN drive fault, motors stopped: {'; '.join(faults)}. "
                                  "Fix it, then deactivate() and activate() again.")
        try:
            self._send_setpoints(applied)
        except can.CanError as err:
            text = f"CAN send failed ({type(err).__name__}: {err})"
            self._latch(text)
            self._stop_axes()
            raise DriveFaultError(f"{text}; the drive stopped every axis it could reach. "
                                  "Check the bus (wiring, termination, bus-off).") from err

    def _read(self) -> DriveState:
        if not self.config.receive_thread:
            self._poll()
        now = self._clock()
        with self._lock:
            self._check_health(now)
            modules = []
            for i in range(len(MODULE_NAMES)):
                d, s = self._drive[i], self._steer[i]
                mod_faults = tuple(f"{a.name}: {', '.join(cp.error_names(a.error))}"
                                   for a in (d, s) if a.error)
                modules.append(WheelState(d.vel / self._to_turns_s, s.pos / self._to_steer_turns,
                                          int(d.enc_ns), int(s.enc_ns), mod_faults))
            return DriveState(tuple(modules), int(now), tuple(self._faults), self.is_active)

    # --- internals ----------------------------------------------------------------------
    def _measured_steers(self) -> list[float]:
        with self._lock:
            lim = self.limits.max_steer_rad
            return [max(-lim, min(lim, a.pos / self._to_steer_turns)) for a in self._steer]

    def _send_setpoints(self, cmd: DriveCommand, force: bool = False) -> None:
        """Each axis's set-point, if it changed or its keep-alive is due (or ``force``)."""
        now = self._clock()
        due = now - int(self.config.setpoint_keepalive_s * 1e9)
        k_v, k_s = self._to_turns_s, self._to_steer_turns
        for axes, values, encode in (
                (self._drive, [m.speed_mps * k_v for m in cmd.modules], cp.encode_input_vel),
                (self._steer, [m.steer_rad * k_s for m in cmd.modules], cp.encode_input_pos)):
            for axis, value in zip(axes, values):
                if not force and value == axis.setpoint and axis.fed_ns > due:
                    continue
                axis.sent_ns = now  # before the send: the reply may arrive before it returns
                axis.setpoint = None  # unknown until the send returns
                self._send_raw(*encode(axis.node_id, value))
                axis.setpoint, axis.fed_ns = value, now

    def _send_msg(self, msg: cp.Message) -> None:
        self._send_raw(*cp.encode(msg))

    def _send_raw(self, arb_id: int, data: bytes) -> None:
        bus = self._bus
        if bus is None:
            raise can.CanOperationError("bus is not open")
        frame = can.Message(arbitration_id=arb_id, data=data, is_extended_id=False)
        # Lock order: never take self._lock while holding self._tx_lock (the rx thread sends
        # stop frames while holding self._lock).
        error: can.CanError | None = None
        with self._tx_lock:
            try:
                bus.send(frame, timeout=self.config.send_timeout_s)
                self._tx_count += 1
            except can.CanError as err:
                error = err
        if error is not None:
            with self._lock:
                self._stats["send_errors"] += 1
            raise error
        if self._recorder is not None or self._taps:
            frame.timestamp = time.time()
            if self._recorder is not None:
                self._recorder.record(frame, rx=False)
            for sink in self._taps:
                sink.record(frame, rx=False)

    def _stop_axes(self) -> None:
        """Best effort: zero speed on every drive axis, steering held (feeds the watchdogs)."""
        held = tuple(float(s) for s in self._last_applied.steers())
        for a in self._axes.values():
            a.setpoint = None  # the next write sends every axis again
        for a in self._drive:
            try:
                self._send_raw(*cp.encode_input_vel(a.node_id, 0.0))
            except can.CanError:
                pass
        for a, steer in zip(self._steer, held):
            try:
                self._send_raw(*cp.encode_input_pos(a.node_id, steer * self._to_steer_turns))
            except can.CanError:
                pass
        self._last_applied = DriveCommand.stop(held)

    def _idle_all(self) -> None:
        for a in self._drive:
            try:
                self._send_raw(*cp.encode_input_vel(a.node_id, 0.0))
            except can.CanError:
                pass
        for a in self._axes.values():
            try:
                self._send_msg(cp.SetAxisState(a.node_id, cp.AxisState.IDLE))
            except can.CanError as err:
                self._latch(f"could not set {a.name} (node {a.node_id}) IDLE: {err}")

    def _latch(self, text: str) -> None:
        with self._lock:
            if text not in self._faults:
                self._faults.append(text)

    def _check_health(self, now: int) -> None:
        """Latch faults for lost nodes (always) and, when armed, axes out of closed loop."""
        timeout_ns = int(self.config.heartbeat_timeout_s * 1e9)
        new = []
        for a in self._axes.values():
            if a.hb_ns is not None and now - a.hb_ns > timeout_ns:
                new.append(f"node {a.node_id} ({a.name}) lost: no heartbeat for "
                           f"{(now - a.hb_ns) / 1e9:.3f} s (timeout "
                           f"{self.config.heartbeat_timeout_s} s)")
            elif self._armed and (a.state != cp.AxisState.CLOSED_LOOP_CONTROL or a.error):
                errs = ", ".join(cp.error_names(a.error)) or "no error bits"
                new.append(f"node {a.node_id} ({a.name}) left closed loop: state "
                           f"{_state_name(a.state)}, errors {errs}")
        fresh = [t for t in new if not any(t.split(":")[0] == f.split(":")[0]
                                           for f in self._faults)]
        if fresh:
            self._faults.extend(fresh)
            self._stats["faults"] += len(fresh)
            if self._armed:
                self._stop_axes()

    def _on_frame(self, frame: can.Message, now: int) -> None:
        stats = self._stats
        stats["rx_frames"] += 1
        if self._recorder is not None:
            self._recorder.record(frame, rx=True)
        for sink in self._taps:
            sink.record(frame, rx=True)
        try:
            msg = cp.decode(frame.arbitration_id, frame.data, is_extended_id=frame.is_extended_id,
                            is_remote_frame=frame.is_remote_frame,
                            is_error_frame=frame.is_error_frame, node_ids=self._ids)
        except cp.FrameError as err:
            stats[f"malformed_{err.reason}"] += 1
            return
        axis = self._axes[msg.node_id]
        if isinstance(msg, cp.EncoderEstimates):
            axis.pos, axis.vel, axis.enc_ns = msg.pos_turns, msg.vel_turns_s, now
            axis.enc_count += 1
            if axis.sent_ns is not None:
                self._latencies.append(now - axis.sent_ns)
                axis.sent_ns = None
        elif isinstance(msg, cp.Heartbeat):
            axis.hb_ns, axis.state, axis.error = now, msg.axis_state, msg.axis_error
            axis.hb_count += 1
        elif isinstance(msg, cp.ErrorStatus):
            axis.error = msg.active_errors
        else:
            stats["ignored_host_commands"] += 1  # another host on the bus

    def _poll(self) -> None:
        bus = self._bus
        if bus is None:
            return
        while True:
            try:
                frame = bus.recv(timeout=0)
            except can.CanError:
                self._stats["rx_errors"] += 1
                return
            if frame is None:
                return
            with self._lock:
                self._on_frame(frame, self._clock())

    def _rx_loop(self) -> None:
        bus = self._bus
        assert bus is not None
        last_check = 0
        while not self._stop_rx.is_set():
            timeout = 0.005
            gate = self._gate
            if gate is not None:
                left = gate.left()
                if left < 0.0005 and not gate.overdue(0.01):
                    left = gate.wait(0.01, 0.0005)  # the loop computes: wait for its sleep
                if left >= 0.0005:
                    timeout = min(timeout, left)
                # else the loop has computed for 10 ms (a long call): receive anyway
            try:
                frame = bus.recv(timeout=timeout)
            except can.CanError:
                with self._lock:
                    self._stats["rx_errors"] += 1
                time.sleep(0.001)
                continue
            except Exception:  # bus shut down under us
                if self._stop_rx.is_set():
                    return
                raise
            with self._lock:
                now = self._clock()
                if frame is not None:
                    self._on_frame(frame, now)
                if now - last_check >= 5_000_000:  # every 5 ms is plenty against 250 ms
                    self._check_health(now)
                    last_check = now

    def _wait_for(self, missing: Callable[[], list[_Axis]], timeout_s: float, what: str,
                  label: str) -> None:
        deadline = self._clock() + int(timeout_s * 1e9)
        while True:
            if not self.config.receive_thread:
                self._poll()
            with self._lock:
                left = missing()
                if not left:
                    return
                if self._clock() >= deadline:
                    names = ", ".join(_describe(a) for a in left)
                    raise DeviceTimeoutError(
                        f"CanDrive.{what}() timed out after {timeout_s} s on "
                        f"{self.config.interface}:{self.config.channel}: {label} {names}. Check "
                        "power, wiring, termination and node ids (soccerbot can-check).")
            self._sleep(0.01)

    def _shutdown(self) -> None:
        self._stop_rx.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
        if self._own_recorder is not None:
            self._own_recorder.close()
            self._own_recorder = self._recorder = None


def _describe(a: _Axis) -> str:
    parts = [a.name]
    if a.hb_ns is not None:
        parts.append(_state_name(a.state))
    if a.error:
        parts.append("errors " + "|".join(cp.error_names(a.error)))
    return f"node {a.node_id} ({', '.join(parts)})"


def _state_name(state: int) -> str:
    try:
        return cp.AxisState(state).name
    except ValueError:
        return f"state {state}"
