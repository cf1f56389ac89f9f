"""Clocks for the control loop and the loop's timing statistics.

The loop takes its clock as an argument (DESIGN.md): :class:`WallClock` on the robot
(``time.monotonic_ns`` and absolute-deadline sleeps), a lock-step simulator clock in the sim
(``hal.pybullet_backends.SimClock``: ``sleep_until`` steps the physics), and
:class:`ManualClock` (simulated time with no physics behind it, for the fake backends).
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
        """``{"median": , "p99": , "max": }`` in milliseconds (NaN when empty)."""
        v = self.values()
        if len(v) == 0:
            return {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
        return {
            "median": float(np.median(v)) / 1e6,
            "p99": float(np.percentile(v, 99)) / 1e6,
            "max": float(v.max()) / 1e6,
        }


class LoopStats:
    """Timing of the loop: per-section compute time, period jitter, overruns, queue drops.

    Sections are timed with ``time.perf_counter_ns`` (real compute, also in the simulator);
    the period jitter ``|actual period - nominal|`` and the wake-up lateness are measured on
    the loop's own clock (zero in lock-step).
    """

    def __init__(self, sections: tuple[str, ...], capacity: int = 1 << 16) -> None:
        self.sections = {name: SeriesStats(capacity) for name in sections}
        self.compute = SeriesStats(capacity)  #: all sections of a cycle
        self.compute_excl_capture = SeriesStats(capacity)  #: minus a capture done inline
        self.jitter = SeriesStats(capacity)
        self.lateness = SeriesStats(capacity)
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
            "compute_ms": self.compute.summary_ms(),
            "compute_excl_capture_ms": self.compute_excl_capture.summary_ms(),
            "jitter_ms": self.jitter.summary_ms(),
            "lateness_ms": self.lateness.summary_ms(),
            "sections_ms": {k: s.summary_ms() for k, s in self.sections.items()},
            "queue_drops": dict(drops or {}),
        }


def format_summary(summary: dict) -> str:
    """A few human-readable lines of :meth:`LoopStats.summary`."""

    def fmt(d: dict[str, float]) -> str:
        return f"median {d['median']:.3f} / p99 {d['p99']:.3f} / max {d['max']:.3f} ms"

    lines = [
        f"cycles {summary['cycles']}, decisions {summary['decisions']}, "
        f"overruns {summary['overruns']} (skipped deadlines {summary['skipped_deadlines']})",
        f"compute per cycle: {fmt(summary['compute_ms'])}",
        f"compute excl. inline capture: {fmt(summary['compute_excl_capture_ms'])}",
        f"period jitter: {fmt(summary['jitter_ms'])}",
    ]
    for name, d in summary["sections_ms"].items():
        lines.append(f"  {name:<10} {fmt(d)}")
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
