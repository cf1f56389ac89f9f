"""The real-time control loop: camera -> perception -> controller -> kinematics -> safety -> drive.

One cycle, every ``1 / rate_hz`` seconds on absolute deadlines ``t0 + k * period`` of the
clock it is given (:mod:`robot.timing`):

1. ``capture``: take the newest frame (from the capture thread, or render it inline in
   lock-step simulation).
2. ``drive_read``: the drive's measured state and faults.
3. ``perceive``: image features (``perception.extract_features``) of a new frame.
4. ``decide``: the controller (``act(features, stamp_ns) -> action index``). The policy decides
   only every ``decision_period_s`` (``CONTROL_PERIOD_S`` = 0.1 s, the step the policy was
   trained on) and the loop holds that action in between; the loop itself runs faster
   (30 Hz) so that the safety checks, slew limiting and the drive's set-points run at the
   loop rate.
5. ``act``: kinematics (action -> four module speeds and angles), the safety checks
   (:mod:`robot.safety`) and ``drive.write``; when any stop condition holds the drive gets
   ``stop()`` this same cycle.
6. ``publish``: everything to the recorder and the telemetry link; both take the data
   without blocking (bounded queues on their own threads, oldest dropped and counted).

A deadline that is missed entirely is skipped (no burst of catch-up cycles) and counted.
Capture modes: ``"thread"`` (free-running capture thread: real cameras, whose ``read()``
blocks in C without the GIL), ``"triggered"`` (the capture thread grabs one frame right after
each cycle, so a renderer that holds the GIL does not delay the loop's wake-up: pybullet on
the wall clock), ``"inline"`` (the loop reads the camera itself: lock-step simulation).
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hal.errors import HalError
from hal.types import DriveCommand, Frame, WheelCommand
from robot import safety as S
from robot.timing import Clock, IdleWindow, LoopStats, is_lockstep
from spec.field import CONTROL_PERIOD_S
from spec.kinematics import NUM_ACTIONS, twist_of_action, twist_to_modules

SECTIONS = ("capture", "drive_read", "perceive", "decide", "act", "publish")
CAPTURE_MODES = ("auto", "thread", "triggered", "inline")


@runtime_checkable
class Controller(Protocol):
    """What the loop drives: ``learning.controller.LearnedController`` and the scripted ones."""

    def reset(self) -> None: ...

    def act(self, features: np.ndarray, stamp_ns: int) -> int:
        """Action index 0..6 (``spec.kinematics.ACTIONS``) for the feature vector (20,)."""
        ...


@dataclass(frozen=True, slots=True)
class LoopConfig:
    """Config of :class:`ControlLoop`.

    Attributes:
        rate_hz: loop rate.
        decision_period_s: how often the controller decides (the loop holds its action).
        capture: ``"auto"`` (inline on a lock-step clock, else ``"thread"``), ``"thread"``,
            ``"triggered"`` or ``"inline"`` (see the module docstring).
        rt_priority: SCHED_FIFO priority for the loop thread (0 = leave the scheduler alone).
        cpu: CPU to pin the loop thread to (-1 = no pinning).
        record_images_every: record every n-th camera frame (0 = no images).
        record_can_frames: record the CAN frames the drive sends and receives
            (``/can/frames``; CAN drives only).
        pace_helpers: on the wall clock, the recorder's writer and the CAN drive's receive
            thread run only while the loop sleeps (:class:`robot.timing.IdleWindow`).
        perception_threads: OpenCV's worker threads (``cv2.setNumThreads``, set by
            :meth:`ControlLoop.start`). 1: perception runs on the loop's thread alone, so its
            cost is the loop thread's CPU time and the other cores stay free for capture, CAN
            and recording; OpenCV's default (one per core) makes each call wait for a worker
            that the other threads of a 2-core robot keep busy. 0 = leave OpenCV's setting.
    """

    rate_hz: float = 30.0
    decision_period_s: float = CONTROL_PERIOD_S
    capture: str = "auto"
    rt_priority: int = 0
    cpu: int = -1
    record_images_every: int = 3
    record_can_frames: bool = False
    perception_threads: int = 1
    pace_helpers: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 1000):
            raise ValueError(f"rate_hz must be in (0, 1000], got {self.rate_hz}")
        if not (math.isfinite(self.decision_period_s) and self.decision_period_s > 0):
            raise ValueError(f"decision_period_s must be positive, got {self.decision_period_s}")
        if self.decision_period_s < 1.0 / self.rate_hz - 1e-9:
            raise ValueError(
                f"decision_period_s ({self.decision_period_s}) must be at least one loop "
                f"period (1/rate_hz = {1.0 / self.rate_hz:.4f} s)")
        if self.capture not in CAPTURE_MODES:
            raise ValueError(f"capture must be one of {list(CAPTURE_MODES)}, got {self.capture!r}")
        if not 0 <= self.rt_priority <= 99:
            raise ValueError(f"rt_priority must be in 0..99, got {self.rt_priority}")
        if self.cpu < -1:
            raise ValueError(f"cpu must be -1 (no pinning) or a CPU index, got {self.cpu}")
        if self.perception_threads < 0:
            raise ValueError(f"perception_threads must be >= 0, got {self.perception_threads}")
        if self.record_images_every < 0:
            raise ValueError(f"record_images_every must be >= 0, got {self.record_images_every}")

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.rate_hz))


class CaptureThread:
    """Reads a camera on its own thread and keeps the newest frame.

    ``triggered=True``: one ``read()`` per :meth:`trigger` (phase-locked to the loop);
    otherwise it reads as fast as the camera delivers. A camera error is kept in ``error``
    and capture stops (the loop's frame watchdog then stops the motors).
    """

    #: the thread's name (``tests/conftest.py`` looks for threads left running by it)
    THREAD_NAME = "camera-capture"

    def __init__(self, camera, triggered: bool = False) -> None:
        self._camera = camera
        self._triggered = triggered
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._go = threading.Event()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self.frames = 0
        self._thread = threading.Thread(target=self._run, name=self.THREAD_NAME, daemon=True)

    def start(self) -> CaptureThread:
        self._thread.start()
        return self

    @property
    def thread(self) -> threading.Thread:
        return self._thread

    def latest(self) -> Frame | None:
        with self._lock:
            return self._latest

    def trigger(self) -> None:
        self._go.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            if self._triggered:
                self._go.wait(0.1)
                if not self._go.is_set():
                    continue
                self._go.clear()
            try:
                frame = self._camera.read()
            except Exception as err:  # kept for the loop; the frame watchdog stops the motors
                self.error = err
                return
            with self._lock:
                self._latest = frame
            self.frames += 1

    def stop(self) -> None:
        self._stop.set()
        self._go.set()
        self._thread.join(timeout=2.0)


@functools.cache
def _action_modules(action: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Speeds and steering angles of one action's modules (a wheel at rest has speed 0.0)."""
    speed, steer = twist_to_modules(*twist_of_action(action))
    return tuple(float(v) for v in speed), tuple(float(a) for a in steer)


def action_command(action: int, hold_steer_rad) -> DriveCommand:
    """Module set-points of action ``action`` (0..6); wheels at rest keep their angle. Pure.

    Called every cycle: the kinematics of the 7 actions are computed once (numpy calls on
    4-element arrays cost ~0.1 ms a cycle here).
    """
    if not 0 <= int(action) < NUM_ACTIONS:
        raise ValueError(f"action index must be in 0..{NUM_ACTIONS - 1}, got {action!r}")
    speed, steer = _action_modules(int(action))
    return DriveCommand(tuple(WheelCommand(v, float(h) if v == 0.0 else a)
                              for v, a, h in zip(speed, steer, hold_steer_rad)))


def _default_perceive(image: np.ndarray):
    from perception import extract_features

    return extract_features(image)


def _feature_vector(features: Any) -> np.ndarray:
    return np.asarray(features.vector() if hasattr(features, "vector") else features, float)


class ControlLoop:
    """The control loop (see the module docstring).

    Args:
        drive: a configured :class:`hal.interfaces.Drive` (the loop activates it when armed,
            deactivates it when disarmed).
        camera: a configured :class:`hal.interfaces.Camera`.
        controller: a :class:`Controller`.
        clock: a :class:`robot.timing.Clock`.
        config: :class:`LoopConfig`.
        safety: the :class:`robot.safety.SafetyMonitor` (shared with the telemetry link).
        perceive: image (H, W, 3) uint8 -> features with ``.vector()`` (20,); default
            ``perception.extract_features``.
        recorder: anything with ``write(topic, message, stamp_ns)`` that does not block
            (``logs.Recorder``), or None; what is recorded: :mod:`robot.record`.
        link: the telemetry link (``robot.telemetry.MavlinkLink``) or None: ``publish(dict)``,
            ``statustext(text, severity)``, ``gcs_heartbeat_ns()``.
        events: optional callable returning the simulator's events since the last call
            (``["goal", ...]``); a trial ends on ``goal``, ``timeout`` or ``ball_out``.
        truth: optional callable returning the simulator's true poses (recorded).
        can_tap: a :class:`robot.record.CanFrameTap` on the drive (its frames are recorded).
    """

    def __init__(self, drive, camera, controller: Controller, clock: Clock,
                 config: LoopConfig | None = None, safety: S.SafetyMonitor | None = None,
                 perceive: Callable[[np.ndarray], Any] | None = None, recorder=None,
                 link=None, events: Callable[[], list[str]] | None = None,
                 truth: Callable[[], dict] | None = None, can_tap=None) -> None:
        self.drive, self.camera, self.controller, self.clock = drive, camera, controller, clock
        self.config = config or LoopConfig()
        self.safety = safety or S.SafetyMonitor()
        self.perceive = perceive or _default_perceive
        self.recorder, self.link, self.events = recorder, link, events
        self._log = None
        if recorder is not None:
            from robot.record import LoopRecorder

            self._log = LoopRecorder(recorder, self.config.record_images_every, truth, can_tap)
        self._explain = getattr(controller, "explain", None)
        #: trials run (calls of :meth:`run`; the controller is reset at each)
        self.runs = 0
        self.stats = LoopStats(SECTIONS, lockstep=is_lockstep(clock))
        #: on the wall clock, the loop's sleep: when its helper threads may run (see
        #: :class:`robot.timing.IdleWindow`; ``run`` opens and closes it)
        self.idle = IdleWindow()
        mode = self.config.capture
        if mode == "auto":
            mode = "inline" if is_lockstep(clock) else "thread"
        self.capture_mode = mode
        self._capture: CaptureThread | None = None
        self._stop_requested = False
        self._stop_why = ""
        self._last_reasons: tuple[str, ...] = ()
        self._action = 0
        self._applied = DriveCommand.stop()
        self._features = None
        self._vector: np.ndarray | None = None
        self._frame: Frame | None = None
        self._frame_seq = -1
        self._next_decision_ns: int | None = None
        self._prev_end_ns: int | None = None
        self._prev_start_ns: int | None = None
        self._drive_state = None
        self.drive_errors = 0
        self.last_drive_error = ""
        #: added to every recorded stamp (the simulator's clock restarts at 0 every trial)
        self.stamp_offset_ns = 0

    # ---- control from outside -------------------------------------------------------------
    def request_stop(self, why: str = "stop requested") -> None:
        """Ask the loop to end after the current cycle (safe from a signal handler)."""
        self._stop_why = why
        self._stop_requested = True

    @property
    def stop_requested(self) -> bool:
        return self._stop_requested

    @property
    def last_reasons(self) -> tuple[str, ...]:
        """The stop reasons of the last cycle (empty = the drive was moving as commanded)."""
        return self._last_reasons

    @property
    def applied(self) -> DriveCommand:
        return self._applied

    @property
    def capture_thread(self) -> threading.Thread | None:
        """The capture thread (``"thread"``/``"triggered"`` capture, once started)."""
        return self._capture.thread if self._capture is not None else None

    def drops(self) -> dict[str, int]:
        out = {}
        for name, obj in (("recorder", self.recorder), ("telemetry", self.link)):
            if obj is not None and not isinstance(getattr(obj, "dropped", None), int):
                obj = getattr(obj, "stats", None)
            n = getattr(obj, "dropped", None) if obj is not None else None
            if isinstance(n, int):
                out[name] = n
        return out

    def summary(self) -> dict:
        return self.stats.summary(self.drops())

    # ---- running ----------------------------------------------------------------------------
    def start(self) -> None:
        """Start the capture thread (if any) and set OpenCV's threads; called by :meth:`run`
        when needed."""
        if self.config.perception_threads:
            try:
                import cv2
            except ImportError:
                pass  # no OpenCV, no perception threads to set: nothing to do
            else:
                cv2.setNumThreads(self.config.perception_threads)
        if self.capture_mode in ("thread", "triggered") and self._capture is None:
            self._capture = CaptureThread(self.camera, triggered=self.capture_mode == "triggered")
            self._capture.start()
            if self.capture_mode == "triggered":
                self._capture.trigger()

    def run(self, max_cycles: int | None = None, duration_s: float | None = None,
            end_events: tuple[str, ...] = ("goal", "timeout", "ball_out")) -> dict:
        """Run cycles until a stop request, ``max_cycles``, ``duration_s`` or an end event.

        Returns:
            ``{"events": [...], "cycles": n, "why": str}`` for this run (a trial in the sim).
        """
        self.start()
        self.controller.reset()
        self.runs += 1
        period = self.config.period_ns
        t0 = self.clock.now_ns()
        end_ns = t0 + int(duration_s * 1e9) if duration_s is not None else None
        self._next_decision_ns = None
        self._prev_end_ns = self._prev_start_ns = None
        seen: list[str] = []
        pace = not self.stats.lockstep
        try:
            why = self._run(t0, period, end_ns, max_cycles, end_events, pace, seen)
        finally:
            self.idle.release()
        return {"events": seen, "cycles": self._cycles_run, "why": why}

    def _run(self, t0: int, period: int, end_ns: int | None, max_cycles: int | None,
             end_events: tuple[str, ...], pace: bool, seen: list[str]) -> str:
        k, cycles, why = 0, 0, ""
        self._cycles_run = 0
        while True:
            if self._stop_requested:
                why = self._stop_why
                break
            if max_cycles is not None and cycles >= max_cycles:
                why = "max_cycles"
                break
            deadline = t0 + k * period
            if end_ns is not None and deadline > end_ns:
                why = "duration"
                break
            if pace:  # helper threads may run until shortly before the deadline
                self.idle.open(deadline)
            self.clock.sleep_until(deadline)
            if pace:
                self.idle.close()
            events = list(self.events()) if self.events is not None else []
            seen.extend(events)
            self.cycle(deadline, events)
            cycles += 1
            self._cycles_run = cycles
            done = [e for e in events if e in end_events]
            if done:
                why = done[0]
                break
            # Next deadline; skip those already missed.
            k += 1
            now = self.clock.now_ns()
            if now > t0 + k * period:
                missed = (now - (t0 + k * period)) // period + 1
                self.stats.skipped_deadlines += int(missed)
                k += int(missed)
        return why

    def cycle(self, deadline_ns: int, events: list[str] | None = None) -> None:
        """One cycle, for the deadline ``deadline_ns`` (called by :meth:`run`)."""
        cfg, clock, st = self.config, self.clock, self.stats
        pc, tt = time.perf_counter_ns, time.thread_time_ns
        now = clock.now_ns()
        st.cycles += 1
        if self._prev_start_ns is not None:
            st.jitter.add(abs((now - self._prev_start_ns) - cfg.period_ns))
        st.lateness.add(max(0, now - deadline_ns))
        self._prev_start_ns = now

        t_a, c_a = pc(), tt()
        frame = self._grab()
        t_b, c_b = pc(), tt()
        faults = self._read_drive()
        t_c, c_c = pc(), tt()
        perceived = frame is not None and frame.seq != self._frame_seq
        if perceived:
            self._frame_seq = frame.seq
            try:
                self._features = self.perceive(frame.image)
                self._vector = _feature_vector(self._features)
            except Exception as err:  # a perception bug must not move the robot blindly
                self._features, self._vector = None, None
                self.last_drive_error = f"perception failed: {err}"
        finite = self._vector is not None and bool(np.all(np.isfinite(self._vector)))
        t_d, c_d = pc(), tt()
        decided = False
        if finite and (self._next_decision_ns is None or now >= self._next_decision_ns):
            self._action = int(self.controller.act(self._vector, now))
            if not 0 <= self._action < NUM_ACTIONS:
                raise ValueError(f"controller returned action {self._action}, not in 0..6")
            step = int(round(cfg.decision_period_s * 1e9))
            self._next_decision_ns = (now + step if self._next_decision_ns is None
                                      else max(self._next_decision_ns + step, now))
            st.decisions += 1
            decided = True
        t_e, c_e = pc(), tt()
        gcs = self.link.gcs_heartbeat_ns() if self.link is not None else None
        reasons = self.safety.check(
            now_ns=now, frame_stamp_ns=frame.stamp_ns if frame is not None else None,
            drive_faults=faults, features_finite=finite, gcs_heartbeat_ns=gcs)
        if self._stop_requested:
            reasons = reasons + (S.SHUTDOWN,)
        self._apply(reasons)
        t_f, c_f = pc(), tt()
        self._publish(now, frame if perceived else None, decided, reasons, events or [])
        if self.capture_mode == "triggered" and self._capture is not None:
            self._capture.trigger()
        t_g, c_g = pc(), tt()
        sections = (t_b - t_a, t_c - t_b, t_d - t_c, t_e - t_d, t_f - t_e, t_g - t_f)
        cpu = (c_b - c_a, c_c - c_b, c_d - c_c, c_e - c_d, c_f - c_e, c_g - c_f)
        for name, dt, dc in zip(SECTIONS, sections, cpu):
            if name == "perceive" and not perceived:
                continue  # the perception figures are per frame
            st.sections[name].add(dt)
            st.cpu_sections[name].add(dc)
        st.compute.add(t_g - t_a)
        inline = self.capture_mode == "inline"  # then capture is the renderer, on this thread
        st.compute_excl_capture.add(t_g - t_a - (t_b - t_a if inline else 0))
        st.cpu.add(c_g - c_a - (c_b - c_a if inline else 0))
        # An overrun: this cycle ended after the next deadline. The safety check of the
        # next cycle sees the count (so a pile-up stops the motors one cycle later).
        end = clock.now_ns()
        overran = end > deadline_ns + cfg.period_ns
        if overran:
            st.overruns += 1
        self.safety.note_cycle(overran)
        self._publish_timing(now, sections, cpu, t_g - t_a, overran, reasons)
        self._prev_end_ns = end

    # ---- the sections ---------------------------------------------------------------------
    def _grab(self) -> Frame | None:
        if self.capture_mode == "inline":
            try:
                self._frame = self.camera.read()
            except HalError as err:
                self.last_drive_error = f"camera: {err}"
            return self._frame
        if self._capture is None:
            return None
        return self._capture.latest()

    def _read_drive(self) -> tuple[str, ...]:
        try:
            state = self.drive.read()
            self._drive_state = state
        except HalError as err:
            self.drive_errors += 1
            self.last_drive_error = str(err)
            return (f"drive read failed: {err}",)
        return state.all_faults()

    def _apply(self, reasons: tuple[str, ...]) -> None:
        drive = self.drive
        armed = self.safety.armed
        try:
            if armed and not drive.is_active and S.ESTOP not in reasons:
                drive.activate()
            elif not armed and drive.is_active:
                drive.stop()
                drive.deactivate()
        except HalError as err:
            self.drive_errors += 1
            self.last_drive_error = str(err)
            reasons = reasons + (S.DRIVE_FAULT,)
        if reasons:
            if not self._stop_drive() and S.DRIVE_FAULT not in reasons:
                reasons = reasons + (S.DRIVE_FAULT,)
            self._applied = drive.last_applied if hasattr(drive, "last_applied") else \
                DriveCommand.stop(tuple(self._applied.steers()))
        else:
            target = action_command(self._action, self._applied.steers())
            dt = self.config.period_ns / 1e9
            limited = S.limit_command(self.safety.config, target, self._applied, dt)
            try:
                self._applied = drive.write(limited)
            except HalError as err:
                self.drive_errors += 1
                self.last_drive_error = str(err)
                self._stop_drive()
                self._applied = DriveCommand.stop(tuple(self._applied.steers()))
                reasons = (S.DRIVE_FAULT,)
        if reasons != self._last_reasons:
            self._on_change(reasons)
        self._last_reasons = reasons

    def _stop_drive(self) -> bool:
        """Send a stop; a stop that fails (bus-off, a dead node's link) is counted and
        reported, not raised: the loop keeps cycling and keeps sending stops."""
        try:
            self.drive.stop()
            return True
        except HalError as err:
            self.drive_errors += 1
            self.last_drive_error = str(err)
            return False

    def _on_change(self, reasons: tuple[str, ...]) -> None:
        if self.link is None:
            return
        text = "moving" if not reasons else "stopped: " + ",".join(reasons)
        severity = 4 if (set(reasons) - {S.NOT_ARMED}) else 6  # WARNING / INFO
        self.link.statustext(text, severity)

    def _publish(self, now: int, frame: Frame | None, decided: bool, reasons,
                 events: list[str]) -> None:
        log, off = self._log, self.stamp_offset_ns
        if log is not None:
            step = self.stats.cycles - 1
            if frame is not None:
                log.frame(frame, self._features, step, off)
            if decided:
                info = self._explain() if self._explain is not None else {}
                log.decision(now + off, step, self.runs - 1, self._frame_seq, self._action,
                             info)
            log.cycle(now + off, step, self._applied, self._drive_state, self.safety, reasons,
                      events, off)
        if self.link is not None and decided:
            self.link.publish({"action": self._action, "stopped": bool(reasons),
                               "cycles": self.stats.cycles, "overruns": self.stats.overruns})

    def _publish_timing(self, now: int, sections_ns, cpu_ns, total_ns: int, overran: bool,
                        reasons) -> None:
        if self.recorder is None:
            return
        self.recorder.write("/loop/timing", {
            "cycle": self.stats.cycles, "period_s": self.config.period_ns / 1e9,
            "total_s": total_ns / 1e9, "overrun": overran,
            "sections_s": {k: v / 1e9 for k, v in zip(SECTIONS, sections_ns)},
            "cpu_sections_s": {k: v / 1e9 for k, v in zip(SECTIONS, cpu_ns)},
            "stop_reasons": list(reasons), "armed": self.safety.armed,
            "estop": self.safety.estop_latched}, now + self.stamp_offset_ns)

    # ---- shutdown ---------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Stop the motors, deactivate the drive and stop the capture thread. Idempotent."""
        try:
            self.drive.stop()
            self.drive.deactivate()
        finally:
            self._applied = DriveCommand.stop(tuple(self._applied.steers()))
            if self.recorder is not None:
                self.recorder.write("/drive/command", self._applied,
                                    max(0, self.clock.now_ns()) + self.stamp_offset_ns)
            if self._capture is not None:
                self._capture.stop()
                self._capture = None
