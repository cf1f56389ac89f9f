"""Simulated motor-controller nodes that speak :mod:`hal.can_protocol` on a python-can bus.

One :class:`SimAxisNode` is one ODrive-style axis: the axis state machine (IDLE <->
CLOSED_LOOP_CONTROL, refused while errors are set), a first-order velocity response for drive
axes, rate-limited proportional position control with hard limits for steering axes,
heartbeats (10 Hz) and encoder estimates (100 Hz), and a watchdog: no set-point for longer than
``watchdog_timeout_s`` -> axis IDLE and ``WATCHDOG_TIMER_EXPIRED`` set.

Encoder estimates are phase-locked to the set-points: a node sends one right after it applied a
set-point (unless it answered one less than half a period ago) and otherwise every
``encoder_period_s`` once set-points have stopped for 1.5 periods. With set-points at 100 Hz
this is 100 Hz of feedback that follows each set-point by the bus latency only (how the
benchmark measures set-point-to-feedback latency).

:class:`SimMotorControllers` holds several nodes on one bus object of its own and runs either
on its own thread (:meth:`start`, wall clock) or driven by :meth:`tick` in lock-step simulated
time. Fault injection: :meth:`silence` (a node stops transmitting), :meth:`delay_replies`
(late frames), :meth:`inject_error` (axis error -> IDLE), :meth:`send_error_frame`,
:meth:`send_garbage` (wrong lengths, unknown commands, NaN/inf floats).

Decision: in IDLE a drive axis coasts down with the same time constant as in closed loop (a
simple model of friction), and a steering axis stays where it is. When ``external_plant`` is
set (the pybullet bridge), the node's dynamics are replaced by measurements pushed in with
:meth:`SimAxisNode.set_measured`; :meth:`SimAxisNode.output` is what it asks the plant for.

Run ``python -m hal.can_sim_node --interface remote --channel ws://127.0.0.1:PORT/`` to serve
simulated nodes in a process of their own (until stdin closes or SIGTERM).
"""

from __future__ import annotations

import heapq
import math
import random
import struct
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Literal

import can

from hal import can_protocol as cp
from spec.field import MODULE_STEER_LIMIT_RAD

Kind = Literal["drive", "steer"]


@dataclass(frozen=True, slots=True)
class SimAxisConfig:
    """Behaviour of a simulated axis.

    Attributes:
        heartbeat_period_s: heartbeat interval (10 Hz).
        encoder_period_s: encoder-estimate interval when no set-points arrive (100 Hz).
        watchdog_timeout_s: longest gap between set-points in closed loop; 0 disables.
        velocity_time_constant_s: first-order time constant of the drive velocity response.
        vel_limit_turns_s: |velocity| limit of a drive axis, turns/s.
        steer_gain_1_s: proportional gain of the steering position loop, 1/s.
        steer_vel_limit_turns_s: |velocity| limit of a steering axis, turns/s.
        steer_limit_turns: hard limit |position| of a steering axis, turns (targets clipped).
        reply_to_setpoints: send encoder estimates right after each set-point (phase lock).
    """

    heartbeat_period_s: float = 0.1
    encoder_period_s: float = 0.01
    watchdog_timeout_s: float = 0.2
    velocity_time_constant_s: float = 0.03
    vel_limit_turns_s: float = 20.0
    steer_gain_1_s: float = 30.0
    steer_vel_limit_turns_s: float = 2.0
    steer_limit_turns: float = MODULE_STEER_LIMIT_RAD / (2 * math.pi) + 0.01
    reply_to_setpoints: bool = True

    def __post_init__(self) -> None:
        for name in ("heartbeat_period_s", "encoder_period_s", "velocity_time_constant_s",
                     "vel_limit_turns_s", "steer_gain_1_s", "steer_vel_limit_turns_s",
                     "steer_limit_turns"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.watchdog_timeout_s) and self.watchdog_timeout_s >= 0):
            raise ValueError(f"watchdog_timeout_s must be >= 0 (0 = off), got "
                             f"{self.watchdog_timeout_s}")


class SimAxisNode:
    """One simulated axis. Not thread-safe by itself: :class:`SimMotorControllers` locks."""

    def __init__(self, node_id: int, kind: Kind, config: SimAxisConfig | None = None) -> None:
        if kind not in ("drive", "steer"):
            raise ValueError(f"kind must be 'drive' or 'steer', got {kind!r}")
        cp.arbitration_id(node_id, 0)  # validates the id
        self.node_id = node_id
        self.kind: Kind = kind
        self.config = config or SimAxisConfig()
        self.state = cp.AxisState.IDLE
        self.axis_error = 0
        self.control_mode = cp.ControlMode.VELOCITY if kind == "drive" else cp.ControlMode.POSITION
        self.input_vel = 0.0
        self.input_pos = 0.0
        self.pos_turns = 0.0
        self.vel_turns_s = 0.0
        self.external_plant = False
        self.silent = False
        self.reply_delay_s = 0.0
        self._t: float | None = None
        self._last_feed = 0.0
        self._next_heartbeat = 0.0
        self._next_encoder = 0.0
        self._last_reply = -math.inf

    # --- inputs -------------------------------------------------------------------------
    def handle(self, msg: cp.Message, now: float) -> list[cp.Message]:
        """Apply a host command at time ``now`` (s); returns frames to send at once."""
        self.advance(now)
        closed = self.state == cp.AxisState.CLOSED_LOOP_CONTROL
        if isinstance(msg, cp.SetInputVel):
            self.input_vel = max(-self.config.vel_limit_turns_s,
                                 min(self.config.vel_limit_turns_s, msg.vel_turns_s))
            return self._fed(now) if closed else []
        if isinstance(msg, cp.SetInputPos):
            lim = self.config.steer_limit_turns if self.kind == "steer" else math.inf
            self.input_pos = max(-lim, min(lim, msg.pos_turns))
            return self._fed(now) if closed else []
        if isinstance(msg, cp.SetAxisState):
            if msg.state == cp.AxisState.CLOSED_LOOP_CONTROL:
                if self.axis_error == 0:
                    if self.state != cp.AxisState.CLOSED_LOOP_CONTROL:
                        self.input_pos = self.pos_turns  # arm in place, as ODrive does
                        self.input_vel = 0.0
                    self.state = cp.AxisState.CLOSED_LOOP_CONTROL
                    self._last_feed = now
            elif msg.state == cp.AxisState.IDLE:
                self.state = cp.AxisState.IDLE
        elif isinstance(msg, cp.Estop):
            self.state = cp.AxisState.IDLE
            self.axis_error |= cp.AxisError.ESTOP_REQUESTED
        elif isinstance(msg, cp.ClearErrors):
            self.axis_error = 0
        elif isinstance(msg, cp.SetControllerMode):
            if msg.control_mode in (cp.ControlMode.VELOCITY, cp.ControlMode.POSITION):
                self.control_mode = cp.ControlMode(msg.control_mode)
        elif isinstance(msg, cp.SetLimits):
            pass  # limits are fixed by SimAxisConfig in the simulator
        return []

    def _fed(self, now: float) -> list[cp.Message]:
        self._last_feed = now
        half = self.config.encoder_period_s / 2
        if self.config.reply_to_setpoints and now - self._last_reply >= half:
            # Re-anchor the periodic schedule on the set-points: one estimate per set-point,
            # and the periodic one only when set-points stop for 1.5 periods (so set-point
            # jitter does not add extra estimates).
            self._last_reply = now
            self._next_encoder = now + 1.5 * self.config.encoder_period_s
            return [self.encoder_estimates()]
        return []

    def set_measured(self, pos_turns: float, vel_turns_s: float) -> None:
        """Push measured axis position and velocity (external plant)."""
        self.pos_turns = float(pos_turns)
        self.vel_turns_s = float(vel_turns_s)

    def output(self) -> float:
        """What the axis asks of its plant: turns/s (velocity mode) or turns (position mode).

        Zero velocity / the current position when the axis is not in closed loop.
        """
        closed = self.state == cp.AxisState.CLOSED_LOOP_CONTROL
        if self.control_mode == cp.ControlMode.POSITION:
            return self.input_pos if closed else self.pos_turns
        return self.input_vel if closed else 0.0

    # --- time ---------------------------------------------------------------------------
    def advance(self, now: float) -> None:
        """Integrate the dynamics and run the watchdog up to ``now`` (s)."""
        if self._t is None:
            self._t = now
            self._next_heartbeat = now
            self._next_encoder = now
            return
        dt = now - self._t
        if dt <= 0:
            return
        self._t = now
        cfg = self.config
        closed = self.state == cp.AxisState.CLOSED_LOOP_CONTROL
        if closed and cfg.watchdog_timeout_s > 0 and now - self._last_feed > cfg.watchdog_timeout_s:
            self.state = cp.AxisState.IDLE
            self.axis_error |= cp.AxisError.WATCHDOG_TIMER_EXPIRED
            closed = False
        if self.external_plant:
            return
        if self.control_mode == cp.ControlMode.POSITION:
            if closed:
                # exact first-order step towards the target, rate limited: no overshoot
                step = (self.input_pos - self.pos_turns) * (1 - math.exp(-cfg.steer_gain_1_s * dt))
                max_step = cfg.steer_vel_limit_turns_s * dt
                step = max(-max_step, min(max_step, step))
                self.pos_turns += step
                self.vel_turns_s = step / dt
            else:
                self.vel_turns_s = 0.0
            lim = cfg.steer_limit_turns if self.kind == "steer" else math.inf
            self.pos_turns = max(-lim, min(lim, self.pos_turns))
        else:
            target = self.input_vel if closed else 0.0
            alpha = 1 - math.exp(-dt / cfg.velocity_time_constant_s)
            v0 = self.vel_turns_s
            self.vel_turns_s = v0 + (target - v0) * alpha
            self.pos_turns += 0.5 * (v0 + self.vel_turns_s) * dt

    def due(self, now: float) -> list[cp.Message]:
        """Periodic frames due at ``now`` (heartbeat, encoder estimates)."""
        out: list[cp.Message] = []
        if now >= self._next_heartbeat:
            out.append(self.heartbeat())
            self._next_heartbeat = max(self._next_heartbeat + self.config.heartbeat_period_s,
                                       now)
        if now >= self._next_encoder:
            out.append(self.encoder_estimates())
            self._next_encoder = max(self._next_encoder + self.config.encoder_period_s, now)
        return out

    def next_due(self) -> float:
        return min(self._next_heartbeat, self._next_encoder)

    def heartbeat(self) -> cp.Heartbeat:
        return cp.Heartbeat(self.node_id, self.axis_error, int(self.state), 0, False)

    def encoder_estimates(self) -> cp.EncoderEstimates:
        return cp.EncoderEstimates(self.node_id, self.pos_turns, self.vel_turns_s)


def default_nodes(drive_ids=cp.DEFAULT_DRIVE_NODE_IDS,
                  steer_ids=cp.DEFAULT_STEER_NODE_IDS) -> dict[int, Kind]:
    """Node id -> kind for the robot's 8 axes."""
    nodes: dict[int, Kind] = {n: "drive" for n in drive_ids}
    nodes.update({n: "steer" for n in steer_ids})
    return nodes


class SimMotorControllers:
    """Simulated nodes on one python-can bus of their own.

    Args:
        nodes: node id -> ``"drive"`` or ``"steer"``; default the robot's 8 axes.
        interface, channel, bitrate: the python-can bus to open (ignored when ``bus`` given).
        config: behaviour of every axis.
        bus: an already open bus to use (then :meth:`close` shuts it down too).
    """

    def __init__(self, nodes: dict[int, Kind] | None = None, *, interface: str = "virtual",
                 channel: str = "soccerbot", bitrate: int = 1_000_000,
                 config: SimAxisConfig | None = None, bus: can.BusABC | None = None) -> None:
        nodes = default_nodes() if nodes is None else nodes
        self.config = config or SimAxisConfig()
        self.nodes = {n: SimAxisNode(n, k, self.config) for n, k in nodes.items()}
        self._ids = frozenset(self.nodes)
        filters = [{"can_id": n << cp.COMMAND_BITS, "can_mask": cp.NODE_MASK, "extended": False}
                   for n in sorted(self.nodes)]
        self.bus = bus if bus is not None else can.Bus(
            interface=interface, channel=channel, bitrate=bitrate,
            receive_own_messages=False, can_filters=filters, ignore_config=True)
        self.stats: Counter[str] = Counter()
        self._lock = threading.RLock()
        self._delayed: list[tuple[float, int, cp.Message]] = []
        self._seq = 0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False

    def node(self, node_id: int) -> SimAxisNode:
        return self.nodes[node_id]

    # --- fault injection ----------------------------------------------------------------
    def silence(self, node_id: int, silent: bool = True) -> None:
        """Make a node stop (or resume) transmitting; it keeps receiving."""
        with self._lock:
            self.nodes[node_id].silent = silent

    def delay_replies(self, node_id: int, seconds: float) -> None:
        """Send every frame of ``node_id`` ``seconds`` late (0 = on time)."""
        with self._lock:
            self.nodes[node_id].reply_delay_s = float(seconds)

    def inject_error(self, node_id: int, bits: int = cp.AxisError.MOTOR_OVER_TEMP) -> None:
        """Set axis error bits; the axis drops to IDLE as a real controller would."""
        with self._lock:
            node = self.nodes[node_id]
            node.axis_error |= int(bits)
            node.state = cp.AxisState.IDLE

    def send_error_frame(self) -> None:
        """Put one CAN error frame on the bus."""
        node = min(self.nodes)  # an id that passes the host's acceptance filters
        self._send_raw(can.Message(is_error_frame=True, arbitration_id=node << cp.COMMAND_BITS,
                                   is_extended_id=False, data=b""))

    def send_garbage(self, count: int, seed: int = 0) -> int:
        """Send ``count`` malformed frames that look like ours; returns how many were sent.

        Cycles through: wrong DLC, unknown command, NaN and inf floats.
        """
        rng = random.Random(seed)
        ids = sorted(self.nodes)
        nan = struct.pack("<ff", math.nan, 0.0)
        inf = struct.pack("<ff", 0.0, math.inf)
        for i in range(count):
            node = rng.choice(ids)
            kind = i % 4
            if kind == 0:
                arb, data = cp.arbitration_id(node, cp.Command.GET_ENCODER_ESTIMATES), bytes(
                    rng.randrange(256) for _ in range(rng.choice([0, 1, 3, 5, 7])))
            elif kind == 1:
                arb, data = cp.arbitration_id(node, 0x1E), bytes(8)
            elif kind == 2:
                arb, data = cp.arbitration_id(node, cp.Command.GET_ENCODER_ESTIMATES), nan
            else:
                arb, data = cp.arbitration_id(node, cp.Command.GET_ENCODER_ESTIMATES), inf
            self._send_raw(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        return count

    # --- running ------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Lock-step: handle every received frame, advance to ``now`` (s), send due frames."""
        with self._lock:
            while True:
                frame = self.bus.recv(timeout=0)
                if frame is None:
                    break
                self._on_frame(frame, now)
            self._periodic(now)

    def start(self) -> SimMotorControllers:
        """Run on a thread of its own on the wall clock (``time.monotonic``)."""
        if self._thread is not None:
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="SimMotorControllers",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (nodes keep their state)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)
            self._thread = None

    def close(self) -> None:
        """Stop the thread and shut the bus down. Idempotent."""
        self.stop()
        if not self._closed:
            self._closed = True
            self.bus.shutdown()

    def __enter__(self) -> SimMotorControllers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                wake = min(n.next_due() for n in self.nodes.values())
                if self._delayed:
                    wake = min(wake, self._delayed[0][0])
            timeout = min(max(wake - now, 0.0), 0.005)
            try:
                frame = self.bus.recv(timeout=timeout)
            except can.CanError:
                self.stats["rx_errors"] += 1
                continue
            now = time.monotonic()
            with self._lock:
                while frame is not None:  # handle the whole burst, then the periodic work
                    self._on_frame(frame, now)
                    try:
                        frame = self.bus.recv(timeout=0)
                    except can.CanError:
                        self.stats["rx_errors"] += 1
                        frame = None
                self._periodic(now)

    def _on_frame(self, frame: can.Message, now: float) -> None:
        self.stats["rx_frames"] += 1
        try:
            msg = cp.decode(frame.arbitration_id, frame.data,
                            is_extended_id=frame.is_extended_id,
                            is_remote_frame=frame.is_remote_frame,
                            is_error_frame=frame.is_error_frame, node_ids=self._ids)
        except cp.FrameError as err:
            self.stats[f"malformed_{err.reason}"] += 1
            return
        node = self.nodes[msg.node_id]
        for reply in node.handle(msg, now):
            self._emit(node, reply, now)

    def _periodic(self, now: float) -> None:
        for node in self.nodes.values():
            node.advance(now)
            for msg in node.due(now):
                self._emit(node, msg, now)
        while self._delayed and self._delayed[0][0] <= now:
            _, _, msg = heapq.heappop(self._delayed)
            self._transmit(msg)

    def _emit(self, node: SimAxisNode, msg: cp.Message, now: float) -> None:
        if node.silent:
            return
        if node.reply_delay_s > 0:
            self._seq += 1
            heapq.heappush(self._delayed, (now + node.reply_delay_s, self._seq, msg))
            return
        self._transmit(msg)

    def _transmit(self, msg: cp.Message) -> None:
        arb, data = cp.encode(msg)
        self._send_raw(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def _send_raw(self, frame: can.Message) -> None:
        try:
            self.bus.send(frame, timeout=0.01)
            self.stats["tx_frames"] += 1
        except can.CanError:
            self.stats["tx_errors"] += 1


def main(argv: list[str] | None = None) -> int:
    """Serve the robot's 8 simulated axes on a bus until stdin closes (for subprocess tests)."""
    import argparse
    import signal
    import sys

    p = argparse.ArgumentParser(prog="python -m hal.can_sim_node")
    p.add_argument("--interface", default="virtual")
    p.add_argument("--channel", required=True)
    p.add_argument("--bitrate", type=int, default=1_000_000)
    p.add_argument("--watchdog-timeout-s", type=float, default=0.2)
    args = p.parse_args(argv)
    cfg = SimAxisConfig(watchdog_timeout_s=args.watchdog_timeout_s)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with SimMotorControllers(interface=args.interface, channel=args.channel,
                             bitrate=args.bitrate, config=cfg) as nodes:
        nodes.start()
        print("ready", flush=True)
        threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
        done.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
