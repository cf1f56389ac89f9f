"""The simulated world in a process of its own, reached as the robot reaches its hardware.

On the robot the loop's process holds only the loop and its device drivers: the motor
controllers are on the CAN bus and the world is outside. :class:`SimProcess` gives the wall-
clock simulator the same shape. One child process owns

* the pybullet world (:class:`sim.world.PybulletWorld`), stepped in real time (whole physics
  steps for the wall time that passed, every ~2 ms);
* the simulated motor-controller nodes that move the pybullet robot
  (:class:`hal.can_pybullet.CanPybulletClock`: each physics step the nodes' outputs go to the
  joints and the joints' measurements come back in the nodes' encoder estimates);
* a python-can ``remote`` hub (``can_remote.server.RemoteServer``, the ``python-can-remote``
  package) on 127.0.0.1 on a free port, serving the nodes' virtual bus;
* the camera: on request it renders the learner's view into shared memory, at most
  :data:`CAMERA_FPS` frames a second (a camera's frame rate), and replies with the frame's
  stamp (``time.monotonic_ns`` when the world state was taken: the loop's clock).

The loop's process runs the real :class:`hal.can_drive.CanDrive` (receive thread) on
``interface = "remote"`` (:meth:`SimProcess.drive_config`), a :class:`SimProcessCamera` on its
capture thread (waits on a pipe without the GIL, copies the frame out of shared memory), and
the loop on :class:`SimProcessClock` (the wall clock, plus the world's events).

Why the ``remote`` hub and not ``udp_multicast``: both work on this machine's loopback, but
udp_multicast (a) delivers every frame back to its sender (the drive would read its own
set-points), (b) listens on a fixed port (43113) that ``CanDriveConfig`` cannot change, and
Linux delivers a group's datagrams to every socket on that port, so two runs on one machine
(tests, a benchmark, a colleague's run) would drive each other's robots, and (c) sends with
TTL 1, onto the LAN. The hub is TCP on 127.0.0.1 on a port of its own per run, filters in the
child, and is already how the tests run CanDrive across processes (tests/hal/test_can_buses).

Faults: the child ending (crash, kill) closes the hub's socket; :class:`SimLinkDriveConfig`
opens the bus through a thin wrapper that turns the closed link into ``can.CanError`` (what a
bus-off SocketCAN bus raises), so the drive does what it does on the robot: nodes lost ->
drive fault -> motors stopped. The camera raises ``DeviceNotConnectedError`` (the frame
watchdog stops the motors), and :meth:`SimProcess.on_exit` callbacks (``soccerbot run``: stop
the loop) get a one-line message with the exit code. The child exits when its parent's end
of the command pipe closes (the parent died) or its parent changes, so it never outlives the
run; it ignores SIGINT (Ctrl-C reaches the whole process group: the parent decides when the
world stops, after the motors).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing import connection, shared_memory
from typing import ClassVar

import can
import numpy as np

from hal.can_drive import CanDriveConfig
from hal.errors import DeviceNotConnectedError, DeviceTimeoutError
from robot.render_process import SharedFrameCamera
from robot.timing import WallClock

#: Frames per second the simulated camera delivers at most (a 30 fps camera).
CAMERA_FPS = 30.0
#: The child steps the world every this long (s); CAN replies wait at most this long.
TICK_S = 0.002
#: Longest stretch of wall time the child catches up in one go (s); more is dropped (counted).
MAX_CATCH_UP_S = 0.25
#: The child's GIL switch interval (s): the hub's threads get the GIL back quickly.
CHILD_SWITCH_INTERVAL_S = 0.001


# ---------------------------------------------------------------------------------------------
# The child process
# ---------------------------------------------------------------------------------------------
class _ContinuousTime:
    """The world as the CAN nodes see it: time that does not restart at ``reset``.

    ``PybulletWorld.time_ns`` restarts at 0 every trial; the nodes tick on it, and the drive
    in the parent times their heartbeats on the wall clock, so after a reset the nodes would
    fall silent for as long as the previous trial lasted. Everything else is the world's.
    """

    def __init__(self, world) -> None:
        self._world = world
        self._offset_ns = 0

    @property
    def time_ns(self) -> int:
        return self._offset_ns + self._world.time_ns

    def reset(self, start=None):
        self._offset_ns += self._world.time_ns
        return self._world.reset(start)

    def __getattr__(self, name):
        return getattr(self._world, name)


@dataclass(frozen=True, slots=True)
class _Spec:
    """What the child builds (pickled to it)."""

    world: object  # sim.world.WorldConfig
    drive: CanDriveConfig  # node ids, gear ratios, the virtual channel of the nodes
    node: object  # hal.can_sim_node.SimAxisConfig or None
    width: int
    height: int
    fps: float
    shm_name: str


def _child_main(cmd, frames, events, spec: _Spec) -> None:
    """The child's main thread: build, say ready (or why not), serve, tear down."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.setswitchinterval(CHILD_SWITCH_INTERVAL_S)
    parent = os.getppid()
    parts: list = []
    try:
        from can_remote.server import RemoteServer

        from hal.can_pybullet import CanPybulletClock
        from sim.camera import DEFAULT_CAMERA
        from sim.world import PybulletWorld

        shm = shared_memory.SharedMemory(name=spec.shm_name)
        parts.append(shm.close)
        world = PybulletWorld(spec.world)
        parts.append(world.close)
        world.reset()
        view = _ContinuousTime(world)
        can_clock = CanPybulletClock(view, spec.drive, spec.node)
        parts.append(can_clock.close)
        server = RemoteServer(host="127.0.0.1", port=0, interface="virtual",
                              channel=spec.drive.channel, ignore_config=True)
        parts.append(server.server_close)
        hub = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2},
                               name="can-hub", daemon=True)
        hub.start()
        parts.append(server.shutdown)
        camera = DEFAULT_CAMERA.with_resolution(spec.width, spec.height)
    except Exception as err:  # reported to the parent, which raises it as one line
        cmd.send(("error", f"{type(err).__name__}: {err}"))
        for close in reversed(parts):
            close()
        return
    cmd.send(("ready", server.server_port))
    image = None
    try:
        image = np.ndarray((spec.height, spec.width, 3), np.uint8, buffer=shm.buf)
        _serve(cmd, frames, events, view, can_clock, camera, image, spec.fps, parent)
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass  # the parent is gone
    finally:
        del image
        for close in reversed(parts):
            close()


def _serve(cmd, frames, events, view, can_clock, camera, image, fps: float,
           parent: int) -> None:
    """Step in real time, answer commands and frame requests, until told to stop."""
    step_ns = round(view.config.physics_step_s * 1e9)
    period_ns = round(1e9 / fps)
    max_owed = round(MAX_CATCH_UP_S * 1e9)
    stats = {"steps": 0, "frames": 0, "dropped_s": 0.0, "max_burst_steps": 0,
             "render_max_ms": 0.0, "render_total_ms": 0.0}
    last = time.monotonic_ns()
    owed = 0
    want_frame = False
    next_frame = 0
    timeout = TICK_S
    while True:
        for conn in connection.wait([cmd, frames], timeout):
            if conn is cmd:
                msg = cmd.recv()
                if msg is None:
                    return
                cmd.send(_command(msg, view, stats))
            else:
                frames.recv()
                want_frame = True
        now = time.monotonic_ns()
        owed += now - last
        last = now
        if owed > max_owed:  # the child was starved: do not replay it all at once
            stats["dropped_s"] += (owed - max_owed) / 1e9
            owed = max_owed
        n = owed // step_ns
        if n:
            names: list[str] = []
            for _ in range(n):
                names.extend(can_clock.step_once())
            can_clock.events.clear()
            owed -= n * step_ns
            stats["steps"] += n
            stats["max_burst_steps"] = max(stats["max_burst_steps"], n)
            if names:
                events.send(names)
        timeout = TICK_S
        if want_frame:
            now = time.monotonic_ns()
            if now >= next_frame:
                stamp = now
                image[...] = view.render(camera)
                render_ms = (time.monotonic_ns() - stamp) / 1e6
                stats["frames"] += 1
                stats["render_total_ms"] += render_ms
                stats["render_max_ms"] = max(stats["render_max_ms"], render_ms)
                frames.send((stamp, view.time_ns))
                want_frame = False
                next_frame = stamp + period_ns
            else:
                timeout = min(TICK_S, (next_frame - now) / 1e9)
        if os.getppid() != parent:
            return  # orphaned (the parent died without closing the pipe)


def _command(msg, view, stats: dict):
    kind = msg[0]
    try:
        if kind == "poses":
            return ("ok", view.poses())
        if kind == "reset":
            return ("ok", view.reset(msg[1]))
        if kind == "stats":
            return ("ok", dict(stats, sim_time_s=view.time_ns / 1e9))
        return ("error", f"unknown command {kind!r}")
    except Exception as err:  # a bad argument must not kill the world
        return ("error", f"{type(err).__name__}: {err}")


# ---------------------------------------------------------------------------------------------
# The parent's side
# ---------------------------------------------------------------------------------------------
LINK_HANDSHAKE_S = 5.0  # least configure/activate wait through the hub, s
#: The heartbeat watchdog on the link to the child, s. The child is a process on a shared,
#: non-real-time machine and its heartbeats cross a websocket hub into a process whose other
#: threads compete for the GIL, so stalls of a few hundred ms happen with nothing wrong in the
#: simulated robot (all eight nodes silent at once for 0.26 s on a busy machine); a robot's
#: bus keeps the 0.3 s ceiling of CanDriveConfig.
#: A child that dies closes the hub's socket and is caught at once, not by this watchdog.
LINK_HEARTBEAT_TIMEOUT_S = 1.0


class SimProcess:
    """The pybullet world, its simulated CAN nodes and its camera in a child process.

    Args:
        world_config: :class:`sim.world.WorldConfig`.
        drive_config: the drive's :class:`hal.can_drive.CanDriveConfig`; its node ids, gear
            ratios and wheel radius configure the nodes, its (virtual) channel names the
            nodes' bus inside the child.
        width, height: camera image size.
        fps: most frames per second the camera delivers.
        node_config: :class:`hal.can_sim_node.SimAxisConfig` of the nodes (None = defaults).
        start_timeout_s: longest wait for the child to be ready.

    Use as a context manager, or :meth:`start` then :meth:`close` (idempotent; stops the
    child, kills it if it does not stop in 5 s).
    """

    def __init__(self, world_config, drive_config: CanDriveConfig | None = None,
                 width: int = 320, height: int = 240, fps: float = CAMERA_FPS,
                 node_config=None, start_timeout_s: float = 60.0) -> None:
        if not (fps > 0 and np.isfinite(fps)):
            raise ValueError(f"fps must be a positive number, got {fps}")
        self.world_config = world_config
        self.drive_config_base = drive_config or CanDriveConfig(channel="soccerbot-sim")
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.node_config = node_config
        self._start_timeout = start_timeout_s
        self._proc = self._cmd = self._frames = self._events = self._shm = None
        self._lock = threading.Lock()
        self._closing = False
        self._callbacks: list = []
        self.url = ""
        self.exit_message = ""

    # --- lifecycle --------------------------------------------------------------------------
    def start(self) -> SimProcess:
        """Spawn the child and wait until it serves (raises ``DeviceNotConnectedError``)."""
        if self._proc is not None:
            return self
        ctx = mp.get_context("spawn")
        self._shm = shared_memory.SharedMemory(create=True, size=self.width * self.height * 3)
        self._cmd, cmd_child = ctx.Pipe()
        self._frames, frames_child = ctx.Pipe()
        self._events, events_child = ctx.Pipe(duplex=False)
        spec = _Spec(self.world_config, self.drive_config_base, self.node_config, self.width,
                     self.height, self.fps, self._shm.name)
        self._proc = ctx.Process(target=_child_main, name="soccerbot-sim", daemon=True,
                                 args=(cmd_child, frames_child, events_child, spec))
        self._proc.start()
        for end in (cmd_child, frames_child, events_child):
            end.close()  # so that the parent sees EOF when the child ends
        try:
            if not self._cmd.poll(self._start_timeout):
                raise DeviceNotConnectedError(
                    f"the simulator process did not start in {self._start_timeout} s")
            kind, value = self._cmd.recv()
        except (EOFError, OSError) as err:
            self.close()
            raise DeviceNotConnectedError(f"the simulator process did not start: "
                                          f"{self.describe_exit()}") from err
        except DeviceNotConnectedError:
            self.close()
            raise
        if kind != "ready":
            self.close()
            raise DeviceNotConnectedError(f"the simulator process could not build the world: "
                                          f"{value}")
        self.url = f"ws://127.0.0.1:{value}/"
        threading.Thread(target=self._watch, name="sim-process-watch", daemon=True).start()
        return self

    def close(self) -> None:
        """Stop the child (kill it after 5 s) and free the pipes and shared memory."""
        self._closing = True
        proc = self._proc
        if proc is not None:
            try:
                self._cmd.send(None)
            except (OSError, ValueError):  # the pipe is already closed: the kill below stops it
                pass
            proc.join(5.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in (self._cmd, self._frames, self._events):
            if conn is not None:
                conn.close()
        if self._shm is not None:
            self._shm.close()
            self._shm.unlink()
        self._cmd = self._frames = self._events = self._shm = None

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def on_exit(self, callback) -> None:
        """Call ``callback(message)`` (on a thread) if the child ends before :meth:`close`."""
        self._callbacks.append(callback)

    def _watch(self) -> None:
        proc = self._proc
        connection.wait([proc.sentinel])
        if self._closing:
            return
        proc.join(1.0)
        self.exit_message = self.describe_exit()
        for callback in self._callbacks:
            callback(self.exit_message)

    def describe_exit(self) -> str:
        """One line: how the child ended (or that it does not answer)."""
        proc = self._proc
        # Its pipes can break a moment before a killed child is reaped, and the watcher thread
        # may be reaping it right now (then this thread's own wait finds no child and says
        # nothing): a failure path may wait that moment before calling it unresponsive.
        deadline = time.monotonic() + 0.5
        while proc is not None and proc.exitcode is None and time.monotonic() < deadline:
            time.sleep(0.01)
        code = proc.exitcode if proc is not None else None
        if code is None:
            return f"the simulator process (pid {self.pid}) is not responding"
        how = (f"killed by {signal.Signals(-code).name}" if code < 0
               else f"exited with code {code}")
        return f"the simulator process (pid {proc.pid}) {how}"

    # --- what the loop's process uses ----------------------------------------------------
    def drive_config(self) -> SimLinkDriveConfig:
        """The parent's CanDrive config: the hub's ``remote`` bus, receive thread on.

        Configure and activate wait at least :data:`LINK_HANDSHAKE_S` each, and a node is
        lost after :data:`LINK_HEARTBEAT_TIMEOUT_S` of silence (at least): the nodes answer
        from another process through a websocket hub, which on a busy machine takes longer
        than a CAN bus's milliseconds (a robot's bus keeps the drive config's own timeouts).
        """
        self._require_started()
        c = self.drive_config_base
        fields = {f.name: getattr(c, f.name) for f in dataclasses.fields(c)}
        fields.update(
            interface="remote", channel=self.url, receive_thread=True,
            configure_timeout_s=max(c.configure_timeout_s, LINK_HANDSHAKE_S),
            activate_timeout_s=max(c.activate_timeout_s, LINK_HANDSHAKE_S),
            heartbeat_timeout_s=max(c.heartbeat_timeout_s, LINK_HEARTBEAT_TIMEOUT_S))
        return SimLinkDriveConfig(**fields)

    def camera(self) -> SimProcessCamera:
        """A camera on the child's frames (configure it, read it on one thread)."""
        return SimProcessCamera(self)

    def clock(self, spin_s: float = 0.0002) -> SimProcessClock:
        """The loop's clock: the wall clock, plus the world's events."""
        return SimProcessClock(self, spin_s)

    def drain_events(self) -> list[str]:
        """The world's events (``"goal"``, ``"collision"``, ...) since the last call."""
        out: list[str] = []
        events = self._events
        if events is None:
            return out
        try:
            while events.poll(0):
                out.extend(events.recv())
        except (EOFError, OSError):
            pass  # the child is gone: _watch reports it
        return out

    def poses(self) -> dict[str, tuple[float, ...]]:
        """The world's poses now (``sim.world.PybulletWorld.poses``)."""
        return self._call("poses")

    def reset(self, start: dict | None = None) -> dict:
        """Start a trial in the child's world (``PybulletWorld.reset``); returns the start."""
        return self._call("reset", start)

    def stats(self) -> dict:
        """The child's counters: physics steps, frames, render times, wall time dropped."""
        return self._call("stats")

    def _call(self, kind: str, *args, timeout_s: float = 10.0):
        self._require_started()
        with self._lock:
            try:
                self._cmd.send((kind, *args))
                if not self._cmd.poll(timeout_s):
                    raise DeviceTimeoutError(f"the simulator process did not answer "
                                             f"{kind!r} in {timeout_s} s")
                status, value = self._cmd.recv()
            except (EOFError, OSError) as err:
                raise DeviceNotConnectedError(self.describe_exit()) from err
        if status != "ok":
            raise ValueError(f"the simulator process refused {kind!r}: {value}")
        return value

    def _require_started(self) -> None:
        if self._cmd is None or not self.url:
            raise DeviceNotConnectedError("the simulator process is not running; start() it")


class SimProcessCamera(SharedFrameCamera):
    """The simulator process's camera, read from the loop's process.

    ``read()`` asks the child for a frame and waits (without the GIL) until it is rendered:
    at most :attr:`SimProcess.fps` frames a second, like a camera's ``read``. The stamp is the
    child's ``time.monotonic_ns`` when the world state was taken (the loop's wall clock).
    Closing it leaves the process running (the :class:`SimProcess` owns it).
    """

    def __init__(self, sim: SimProcess, timeout_s: float = 5.0) -> None:
        super().__init__(sim.width, sim.height, timeout_s)
        self.sim = sim
        self.sim_time_ns = 0  #: the child's simulated time of the last frame

    def _configure(self) -> None:
        self.sim._require_started()
        self._conn, self._shm = self.sim._frames, self.sim._shm

    def _request(self):
        return "frame"

    def _stamp(self, reply) -> int:
        stamp, self.sim_time_ns = reply
        return int(stamp)

    def _gone(self) -> str:
        return self.sim.describe_exit()

    def _close(self) -> None:
        self._conn = self._shm = None


class SimProcessClock(WallClock):
    """:class:`robot.timing.WallClock` plus :meth:`drain_events` of a :class:`SimProcess`."""

    def __init__(self, sim: SimProcess, spin_s: float = 0.0002) -> None:
        super().__init__(spin_s)
        self.sim = sim

    def drain_events(self) -> list[str]:
        return self.sim.drain_events()


# ---------------------------------------------------------------------------------------------
# The CAN link to the child
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class SimLinkDriveConfig(CanDriveConfig):
    """A :class:`CanDriveConfig` whose bus reports a lost link to the simulator as CanError.

    ``can_remote``'s client raises ``WebsocketClosed`` / ``OSError`` when the hub's process
    has gone; CanDrive (like python-can's own buses) expects ``can.CanError`` for a bus that
    fails. Its heartbeat watchdog may be up to 2 s (:data:`LINK_HEARTBEAT_TIMEOUT_S` is what
    :meth:`SimProcess.drive_config` sets). Nothing else differs.
    """

    MAX_HEARTBEAT_TIMEOUT_S: ClassVar[float] = 2.0

    def open_bus(self) -> can.BusABC:
        return _LinkBus(CanDriveConfig.open_bus(self))


class _LinkBus(can.BusABC):
    """Wraps the ``remote`` bus: transport failures become ``can.CanOperationError``."""

    def __init__(self, inner: can.BusABC) -> None:
        self._inner = inner
        self._lost = ""
        super().__init__(channel=getattr(inner, "channel", None))
        self.channel_info = f"{inner.channel_info} (simulator process)"

    def _fail(self, err: BaseException) -> can.CanOperationError:
        if not self._lost:
            self._lost = (f"the CAN link to the simulator process is closed "
                          f"({type(err).__name__}: {err})")
        return can.CanOperationError(self._lost)

    def _recv_internal(self, timeout):
        if self._lost:
            time.sleep(min(timeout, 0.01) if timeout is not None else 0.01)
            raise can.CanOperationError(self._lost)
        try:
            return self._inner.recv(timeout), True  # the hub filtered already
        except can.CanError:
            raise
        except Exception as err:  # WebsocketClosed, OSError: the other end is gone
            raise self._fail(err) from err

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._lost:
            raise can.CanOperationError(self._lost)
        try:
            self._inner.send(msg, timeout)
        except can.CanError:
            raise
        except Exception as err:
            raise self._fail(err) from err

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        try:
            self._inner.shutdown()
        except Exception:  # the link is already gone: close our socket and move on
            sock = getattr(self._inner, "socket", None)
            if sock is not None:
                sock.close()
            can.BusABC.shutdown(self._inner)  # marks it shut down (no second try at exit)
        super().shutdown()
