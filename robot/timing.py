"""Clocks for the control loop and the loop's timing statistics.

The loop takes its clock as an argument (:class:`Clock`: ``now_ns`` and absolute-deadline
``sleep_until``), so that one loop runs on the robot, in lock-step with a simulator and in
tests. Each clock is a different answer to "what moves while the loop sleeps":

==============================================  ==============================================
clock                                           while the loop sleeps
==============================================  ==============================================
:class:`WallClock`                              real time passes (the robot)
:class:`ManualClock`                            nothing: time jumps to the deadline (fakes)
``hal.pybullet_backends.SimClock``              the pybullet world is stepped (lock-step)
``hal.can_pybullet.CanPybulletClock``           the world and its simulated CAN nodes are
                                                stepped (lock-step)
:class:`RealTimeSimClock`                       real time; the world is stepped to catch up
:class:`ThreadedSimClock`                       real time; a thread steps the world and nodes
``robot.sim_process.SimProcessClock``           real time; a child process steps the world
==============================================  ==============================================

Those that step a world live beside it (``hal``, ``robot.sim_process``); :func:`is_lockstep`
tells the two families apart.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Clock(Protocol):
    """What the loop needs of a clock: integer nanoseconds and absolute-deadline sleeps."""

    def now_ns(self) -> int: ...

    def sleep_until(self, t_ns: int) -> None: ...


class WallClock:
    """``time.monotonic_ns`` with absolute-deadline sleeps.

    ``sleep_until`` sleeps with ``time.sleep`` to ``spin_s`` before the deadline, then spins
    (yielding) for the rest: Linux's sleep overshoots by 50-100 us, a short spin removes that
    at the price of ``spin_s`` of one core per cycle.

    Args:
        spin_s: how long before the deadline to stop sleeping and spin (0 = never spin).
    """

    lockstep = False

    def __init__(self, spin_s: float = 0.0002) -> None:
        if spin_s < 0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s}")
        self._spin_ns = int(spin_s * 1e9)

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, t_ns: int) -> None:
        remaining = t_ns - time.monotonic_ns()
        if remaining > self._spin_ns:
            time.sleep((remaining - self._spin_ns) / 1e9)
        while time.monotonic_ns() < t_ns:
            time.sleep(0)


class ManualClock:
    """Simulated time with nothing behind it: ``sleep_until`` jumps there at once.

    ``advance(ns)`` lets a test spend simulated time inside a cycle (to cause overruns).
    ``on_sleep`` (optional) is called with the new time after every jump, so a test can move
    fake devices along.
    """

    lockstep = True

    def __init__(self, start_ns: int = 0) -> None:
        self._t = int(start_ns)
        self.on_sleep = None

    def now_ns(self) -> int:
        return self._t

    def advance(self, ns: int) -> None:
        self._t += int(ns)

    def sleep_until(self, t_ns: int) -> None:
        if t_ns > self._t:
            self._t = int(t_ns)
        if self.on_sleep is not None:
            self.on_sleep(self._t)


def is_lockstep(clock: Clock) -> bool:
    """Whether the clock is simulated (time passes only in ``sleep_until``).

    A clock says so with a ``lockstep`` attribute; without one, any clock that is not a
    :class:`WallClock` is taken as simulated.
    """
    flag = getattr(clock, "lockstep", None)
    return bool(flag) if flag is not None else not isinstance(clock, WallClock)


class IdleWindow:
    """When the loop's helper threads may run Python without delaying the loop.

    CPython runs one thread's Python at a time: a helper thread (the recorder's writer, the
    CAN drive's receive thread) that wants the GIL while the loop computes makes the loop
    hand it over at the next switch interval, and one that holds it when the loop wakes up
    delays the wake-up. The loop opens the window when it goes to sleep, until ``margin_s``
    before its next deadline, and closes it when it wakes; helpers do their work inside it
    (:meth:`left`, :meth:`wait`). Before the loop runs and after it stops the window is
    released: always open, so nothing waits on a loop that is not cycling.

    A helper waits for the window only while the loop has computed for less than a limit
    (:meth:`overdue`, 10 ms for ours): a cycle that blocks longer (a drive's activation waits
    for its nodes, which needs the receive thread) must not starve it.

    Helpers take it duck-typed (``left() -> s``, ``wait(timeout_s, at_least_s) -> s``,
    ``overdue(limit_s) -> bool``): ``logs`` and ``hal`` do not import ``robot``.
    """

    def __init__(self, margin_s: float = 0.002) -> None:
        import threading

        self._cond = threading.Condition()
        self._margin_ns = int(margin_s * 1e9)
        self._until_ns: float = float("inf")
        self._closed_ns = 0

    def open(self, deadline_ns: int) -> None:
        """The loop sleeps until ``deadline_ns`` (``time.monotonic_ns`` time)."""
        with self._cond:
            self._until_ns = deadline_ns - self._margin_ns
            self._cond.notify_all()

    def close(self) -> None:
        """The loop computes."""
        self._closed_ns = time.monotonic_ns()
        self._until_ns = 0

    def release(self) -> None:
        """The loop does not pace anyone (not started, or stopped)."""
        with self._cond:
            self._until_ns = float("inf")
            self._cond.notify_all()

    def left(self) -> float:
        """Seconds left in the window (0 = closed, inf = released)."""
        return max(0.0, (self._until_ns - time.monotonic_ns()) / 1e9)

    def wait(self, timeout_s: float, at_least_s: float = 0.0) -> float:
        """Block (without the GIL) until a window with more than ``at_least_s`` left is
        open, or ``timeout_s`` passed; returns :meth:`left`."""
        with self._cond:
            self._cond.wait_for(lambda: self.left() > at_least_s, timeout_s)
        return self.left()

    def overdue(self, limit_s: float) -> bool:
        """Whether the loop has been computing for longer than ``limit_s``: a long call (a
        drive's activation waits for its nodes) during which helpers must not wait."""
        return self._until_ns == 0 and time.monotonic_ns() - self._closed_ns > limit_s * 1e9


class SeriesStats:
    """A ring buffer of one timing series (nanoseconds) with median / p99 / max."""

    def __init__(self, capacity: int = 1 << 16) -> None:
        self._buf = np.zeros(capacity, dtype=np.int64)
        self._n = 0

    def add(self, value_ns: int) -> None:
        self._buf[self._n % len(self._buf)] = value_ns
        self._n += 1

    @property
    def count(self) -> int:
        return self._n

    def values(self) -> np.ndarray:
        return self._buf[: min(self._n, len(self._buf))]

    def summary_ms(self) -> dict[str, float]:
        """``{"median", "p99", "max", "mean"}`` in milliseconds (NaN when empty) and ``"n"``,
        the number of values."""
        v = self.values()
        if len(v) == 0:
            nan = float("nan")
            return {"median": nan, "p99": nan, "max": nan, "mean": nan, "n": 0}
        return {
            "median": float(np.median(v)) / 1e6,
            "p99": float(np.percentile(v, 99)) / 1e6,
            "max": float(v.max()) / 1e6,
            "mean": float(v.mean()) / 1e6,
            "n": int(len(v)),
        }


class LoopStats:
    """Timing of the loop: per-section compute time, period jitter, overruns, queue drops.

    Sections are timed twice: with ``time.perf_counter_ns`` (wall time, which includes waits
    for the GIL and for the CPU) and with ``time.thread_time_ns`` (the loop thread's own CPU
    time: what the loop's code costs, whatever else the machine runs); ``perceive`` only in
    cycles that perceived a new frame (its figures are per frame). ``cpu`` is a cycle's
    thread CPU time without an inline capture (in lock-step simulation that is the renderer,
    which a robot's camera does not cost the loop). The period jitter ``|actual period -
    nominal|`` and the wake-up lateness are measured on the loop's own clock: meaningless in
    lock-step (simulated time), where they are not printed. ``floor`` is the jitter of an
    empty loop at the same rate on the same machine (:func:`measure_floor`), when measured.
    """

    def __init__(self, sections: tuple[str, ...], capacity: int = 1 << 16,
                 lockstep: bool = False) -> None:
        self.sections = {name: SeriesStats(capacity) for name in sections}
        self.cpu_sections = {name: SeriesStats(capacity) for name in sections}
        self.compute = SeriesStats(capacity)  #: all sections of a cycle, wall time
        self.compute_excl_capture = SeriesStats(capacity)  #: minus a capture done inline
        self.cpu = SeriesStats(capacity)  #: thread CPU time, minus a capture done inline
        self.jitter = SeriesStats(capacity)
        self.lateness = SeriesStats(capacity)
        self.lockstep = bool(lockstep)
        self.floor: dict[str, float] | None = None
        self.cycles = 0
        self.overruns = 0
        self.skipped_deadlines = 0
        self.decisions = 0

    def summary(self, drops: dict[str, int] | None = None) -> dict:
        """Everything as a plain dict (milliseconds), for printing, recording and telemetry."""
        return {
            "cycles": self.cycles,
            "decisions": self.decisions,
            "overruns": self.overruns,
            "skipped_deadlines": self.skipped_deadlines,
            "lockstep": self.lockstep,
            "compute_ms": self.compute.summary_ms(),
            "compute_excl_capture_ms": self.compute_excl_capture.summary_ms(),
            "cpu_ms": self.cpu.summary_ms(),
            "jitter_ms": self.jitter.summary_ms(),
            "floor_ms": self.floor,
            "lateness_ms": self.lateness.summary_ms(),
            "sections_ms": {k: s.summary_ms() for k, s in self.sections.items()},
            "cpu_sections_ms": {k: s.summary_ms() for k, s in self.cpu_sections.items()},
            "queue_drops": dict(drops or {}),
        }


def measure_floor(rate_hz: float, seconds: float, clock: WallClock | None = None
                  ) -> dict[str, float]:
    """Period jitter of an empty loop at ``rate_hz`` on this machine now (ms): the floor the
    loop's own jitter is judged against. Same clock and sleep as the loop; nothing else of
    the loop runs, so what it shows is the rest of the machine (other processes, the
    hypervisor). Blocks for ``seconds``.

    Returns:
        ``{"median", "p99", "max"}`` in ms, plus ``"seconds"`` and ``"rate_hz"``.
    """
    clock = clock or WallClock()
    period = int(round(1e9 / rate_hz))
    n = max(2, int(seconds * rate_hz))
    series = SeriesStats(n)
    t0 = time.monotonic_ns() + period
    prev = None
    for k in range(n):
        clock.sleep_until(t0 + k * period)
        now = time.monotonic_ns()
        if prev is not None:
            series.add(abs(now - prev - period))
        prev = now
    return {**series.summary_ms(), "seconds": float(seconds), "rate_hz": float(rate_hz)}


def _fmt(d: dict[str, float]) -> str:
    return f"median {d['median']:.3f} / p99 {d['p99']:.3f} / max {d['max']:.3f} ms"


def format_summary(summary: dict) -> str:
    """A few human-readable lines of :meth:`LoopStats.summary`.

    Lock-step: the compute per section in the loop thread's CPU time, without the renderer;
    no wall-clock jitter (simulated time has none). Wall clock: the same, plus the period
    jitter beside the machine's floor measured in the same run.
    """
    cpu_sections = summary.get("cpu_sections_ms", summary["sections_ms"])
    lines = [
        f"cycles {summary['cycles']}, decisions {summary['decisions']}, "
        f"overruns {summary['overruns']} (skipped deadlines {summary['skipped_deadlines']})",
        f"compute per cycle, loop thread CPU time without the renderer: "
        f"{_fmt(summary.get('cpu_ms', summary['compute_excl_capture_ms']))}",
    ]
    lockstep = summary.get("lockstep", False)
    for name, d in cpu_sections.items():
        if lockstep and name == "capture":
            lines.append(f"  {'renderer':<10} {_fmt(d)} (inline capture: not counted)")
        else:
            lines.append(f"  {name:<10} {_fmt(d)}")
    if lockstep:
        lines.append("period jitter: none to show (lock-step: the loop runs on simulated time)")
    else:
        lines.append(f"compute per cycle, wall time: {_fmt(summary['compute_excl_capture_ms'])}"
                     " (includes waiting for the CPU and the GIL)")
        j, floor = summary["jitter_ms"], summary.get("floor_ms")
        lines.append(f"period jitter: {_fmt(j)}")
        if floor:
            margin = j["p99"] - floor["p99"]
            lines.append(f"  floor (an empty loop at {floor['rate_hz']:g} Hz on this machine, "
                         f"{floor['seconds']:g} s before the run, "
                         f"{floor.get('scheduling', 'normal priority')}): {_fmt(floor)}; "
                         f"loop p99 - floor p99 = {margin:+.3f} ms")
        lines.append(f"wake-up lateness: {_fmt(summary['lateness_ms'])}")
    if summary["queue_drops"]:
        lines.append("queue drops: " + ", ".join(f"{k} {v}" for k, v in
                                                 summary["queue_drops"].items()))
    return "\n".join(lines)


class RealTimeSimClock(WallClock):
    """The wall clock, with a simulated world kept in step with it.

    ``sleep_until(t)`` first advances ``world`` (``step(seconds)``, default ``world.step``;
    the simulated CAN nodes' clock passes its ``sleep``) by the wall time
    that passed since the previous call, in whole physics steps, then sleeps to ``t``: the
    simulator runs in real time on the loop's thread, between cycles, so a wall-clock loop can
    be benchmarked against the pybullet robot. Frames from the world carry simulated stamps:
    wrap the camera in :class:`RestampedCamera`.

    Events the world reports collect in :attr:`events` until :meth:`drain_events`.
    """

    def __init__(self, world, spin_s: float = 0.0002, step=None) -> None:
        super().__init__(spin_s)
        self.world = world
        self._step = step if step is not None else world.step
        self._last_ns: int | None = None
        self._owed_ns = 0
        self.events: list[str] = []

    def sleep_until(self, t_ns: int) -> None:
        now = time.monotonic_ns()
        if self._last_ns is not None:
            self._owed_ns += now - self._last_ns
            step_ns = int(self.world.config.physics_step_s * 1e9)
            n = int(self._owed_ns // step_ns)
            if n > 0:
                self.events.extend(self._step(n * self.world.config.physics_step_s))
                self._owed_ns -= n * step_ns
        self._last_ns = now
        super().sleep_until(t_ns)

    def drain_events(self) -> list[str]:
        out, self.events = self.events, []
        return out


class RestampedCamera:
    """A camera wrapper that stamps each frame with ``clock_ns()`` when ``read()`` returns.

    For a simulated camera under a wall clock (:class:`RealTimeSimClock`), so that the frame
    watchdog compares times of one clock. Lifecycle calls go to the wrapped camera.
    """

    def __init__(self, camera, clock_ns) -> None:
        self._camera = camera
        self._clock_ns = clock_ns

    def read(self):
        from hal.types import Frame

        f = self._camera.read()
        return Frame(f.image, self._clock_ns(), f.seq)

    def __getattr__(self, name):
        return getattr(self._camera, name)


class ThreadedSimClock(WallClock):
    """The wall clock, with a simulated world stepped in real time on a thread of its own.

    For devices that wait in wall time inside a call (the CAN drive's ``configure`` and
    ``activate`` wait for the simulated nodes' heartbeats): the nodes must keep running while
    the loop's thread is blocked. ``step(seconds)`` (the simulated CAN nodes' clock ``sleep``)
    is called every ``tick_s`` with the wall time owed, in whole physics steps.
    Events collect until :meth:`drain_events`; :meth:`close` stops the thread.
    """

    def __init__(self, step, physics_step_s: float, tick_s: float = 0.002,
                 spin_s: float = 0.0002) -> None:
        import threading

        super().__init__(spin_s)
        self._step, self._dt = step, physics_step_s
        self._tick = tick_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.events: list = []
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="sim-stepper", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        step_ns = int(self._dt * 1e9)
        last = time.monotonic_ns()
        owed = 0
        while not self._stop.wait(self._tick):
            now = time.monotonic_ns()
            owed += now - last
            last = now
            n = owed // step_ns
            if n <= 0:
                continue
            owed -= n * step_ns
            try:
                names = self._step(n * self._dt)
            except Exception as err:  # kept for the caller; the devices' watchdogs react
                self.error = err
                return
            if names:
                with self._lock:
                    self.events.extend(names)

    def drain_events(self) -> list:
        with self._lock:
            out, self.events = self.events, []
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
