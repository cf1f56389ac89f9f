"""The robot's loop, wired in one place: a validated :class:`robot.config.RobotConfig` in, the
control loop and its parts out.

:func:`assemble` builds, in this order, the pybullet world (when the config needs one, or a
child process holding it: :mod:`robot.sim_process`), the loop's clock, the drive and the
camera (backends from :mod:`hal.registry`, each configured with a one-line error that names
it), the recorder, the safety monitor, the controller, the :class:`robot.loop.ControlLoop`
and the MAVLink link. :func:`run_config` runs what :func:`assemble` built: trials in
lock-step with the simulator, or the wall-clock loop until a signal; ``soccerbot run``,
``soccerbot demo``, ``soccerbot evaluate``, ``soccerbot identify``, ``benchmarks/bench_loop.py``
and the tests all go through it.

Signals: SIGINT/SIGTERM end the loop within one cycle; then the motors are stopped, the
drive deactivated and closed, the recording finished. SIGUSR1 is the local reset of the
e-stop latch (on the robot: ``systemctl kill -s USR1 soccerbot``); the ground station cannot
clear it.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hal.errors import ConfigError

#: CPython's GIL switch interval while the loop runs on the wall clock, s.
GIL_SWITCH_INTERVAL_S = 0.0005
#: name of the policy file attached to a log of a learned controller's run
POLICY_ATTACHMENT = "policy.npz"


@dataclass
class LoopResult:
    """What a run of the loop did.

    Attributes:
        trials: trials run (sim), 0 on the wall clock without a simulator.
        goals, collisions: trials that ended in a goal / had at least one collision.
        outcomes: per trial, the event that ended it.
        summary: ``ControlLoop.summary()`` (timing, overruns, queue drops).
        record: the MCAP file written ("" = none).
        notes: what was done about real-time priority and CPU pinning, and other remarks.
    """

    trials: int = 0
    goals: int = 0
    collisions: int = 0
    outcomes: list[str] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    record: str = ""
    notes: list[str] = field(default_factory=list)
    stopped_by: str = ""


def build_controller(cfg):
    """The configured controller; a missing policy file is a :class:`ConfigError`."""
    from robot.rule_controllers import ExploreController, ScriptedController

    c = cfg.controller
    if c.kind == "scripted":
        return ScriptedController(c.scripted)
    if c.kind == "explore":
        return ExploreController(c.explore)
    path = Path(c.policy)
    if not path.is_file():
        raise ConfigError(f"controller policy file {path} does not exist; train one "
                          "(soccerbot demo / soccerbot train) or pass --controller scripted")
    try:
        from learning.controller import LearnedController
    except ImportError as err:
        raise ConfigError(f"the learned controller is not available ({err})") from err
    try:
        ctrl = LearnedController.load(path)
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"controller policy file {path} cannot be loaded: {err}") from err
    trained_pocket = bool(ctrl.policy.meta.get("pocket", False))
    if cfg.sim is not None and trained_pocket != bool(cfg.sim.learner_pocket):
        raise ConfigError(
            f"controller policy file {path} was trained "
            f"{'with' if trained_pocket else 'without'} the ball pocket, but [sim] "
            f"learner_pocket = {str(bool(cfg.sim.learner_pocket)).lower()}; set "
            f"learner_pocket = {str(trained_pocket).lower()} in the config or use a policy "
            "trained for this world")
    trained_keeper = str(ctrl.policy.meta.get("keeper", "box"))
    if cfg.sim is not None and trained_keeper != cfg.sim.keeper_rule:
        raise ConfigError(
            f"controller policy file {path} was trained against the {trained_keeper!r} keeper, "
            f"but [sim] keeper_rule = {cfg.sim.keeper_rule!r}; set keeper_rule = "
            f"{trained_keeper!r} in the config or use a policy trained for this world")
    return ctrl


def _create(device, world, **kwargs):
    """The backend of ``device`` (a :class:`robot.config.DeviceConfig`) from the registry; a
    backend that moves or renders the pybullet world gets it."""
    from hal.registry import create, needs_world

    if world is not None and needs_world(device.kind, device.backend):
        kwargs["world"] = world
    return create(device.kind, device.backend, device.config, **kwargs)


def _can_sim(cfg, world):
    """The CAN drive with simulated nodes moving the pybullet robot, and the loop's clock.

    Lock-step (``clock = "sim"``): ``hal.can_pybullet.make_can_sim`` (the drive polls the
    bus on the simulated clock). Wall clock: the nodes and the world are stepped in real time
    on a thread (:class:`robot.timing.ThreadedSimClock`, because the drive waits for the nodes
    inside ``configure``/``activate``) and the drive receives on its own thread.
    """
    from hal.can_drive import CanDrive
    from hal.can_pybullet import CanPybulletClock, make_can_sim
    from robot.timing import ThreadedSimClock

    if cfg.run.clock == "sim":
        drive, can_clock = make_can_sim(world, cfg.drive.config)
        return drive, can_clock, can_clock
    conf = dataclasses.replace(cfg.drive.config, receive_thread=True)
    can_clock = CanPybulletClock(world, conf)
    clock = ThreadedSimClock(can_clock.sleep, world.config.physics_step_s)
    return CanDrive(conf), clock, _Closing(can_clock, clock)


class _Closing:
    """Closes the stepper thread, then the simulated nodes' bus."""

    def __init__(self, can_clock, stepper) -> None:
        self._parts = (stepper, can_clock)

    def close(self) -> None:
        for part in self._parts:
            part.close()


def _open(dev, what: str):
    """configure() with a one-line error that says which device failed."""
    from hal.errors import HalError

    try:
        dev.configure()
    except HalError as err:
        raise type(err)(f"{what}: {err}") from err
    except OSError as err:
        raise ConfigError(f"{what} cannot be opened: {err}") from err
    return dev


@dataclass
class Assembly:
    """The loop and the parts it was built from (:func:`assemble`); :meth:`close` releases
    them in the right order (the loop's threads, the devices, the simulated CAN nodes, the
    link, the recording, the world).

    Attributes:
        cfg: the config it was built from.
        loop: the :class:`robot.loop.ControlLoop` (None until built).
        world: the pybullet world, the :class:`robot.sim_process.SimProcess` standing for it,
            or None (no simulator).
        sim: the simulator child process, or None.
        clock, drive, camera, recorder, safety, link: the loop's parts (None where unused).
        can_clock: what steps the simulated CAN nodes (closed after the drive), or None.
        floor: the machine's period-jitter floor measured before the devices opened, or None.
    """

    cfg: Any
    log: Callable[[str], None]
    loop: Any = None
    world: Any = None
    sim: Any = None
    clock: Any = None
    drive: Any = None
    camera: Any = None
    recorder: Any = None
    safety: Any = None
    link: Any = None
    can_clock: Any = None
    floor: dict | None = None

    def close(self) -> None:
        """Stop the loop, close the devices, finish the recording, close the world."""
        if self.loop is not None:
            self.loop.shutdown()
        for dev in (self.drive, self.camera):
            if dev is not None:
                dev.close()
        if self.can_clock is not None:
            self.can_clock.close()
        if self.link is not None:
            self.link.close()
        if self.recorder is not None:
            stats = self.recorder.finish()
            self.log(f"recording finished: {self.recorder.path} ({stats.written} messages, "
                     f"{stats.dropped} dropped)")
        if self.sim is not None:
            _log_sim_stats(self.sim, self.log)
            self.sim.close()
        elif self.world is not None:
            self.world.close()

    def __enter__(self) -> Assembly:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _say(line: str) -> None:
    print(line, flush=True)


def assemble(cfg, log: Callable[[str], None] | None = None, controller=None) -> Assembly:
    """Build the loop described by ``cfg`` and the parts it runs on (see the module docstring).

    Args:
        cfg: the validated :class:`robot.config.RobotConfig`.
        log: where progress lines go (default: stdout).
        controller: the controller to run instead of the configured one (it must follow
            :class:`robot.loop.Controller`).

    Returns:
        The :class:`Assembly`; the caller closes it (it is a context manager). When building
        fails, what was built is closed before the error propagates.
    """
    from robot.loop import ControlLoop
    from robot.safety import SafetyMonitor
    from robot.scheduling import measure_machine_floor
    from robot.timing import RealTimeSimClock, RestampedCamera, WallClock

    log = log or _say
    parts = Assembly(cfg, log)
    if controller is None:
        controller = build_controller(cfg)
    if cfg.telemetry.enabled and cfg.telemetry.key_file:
        from robot.telemetry import load_key

        load_key(cfg.telemetry.key_file)  # a bad key file stops the run before anything opens
    try:
        if cfg.sim_process:
            parts.drive, parts.camera, parts.clock, parts.sim = _sim_process(cfg, log)
            parts.world = parts.sim  # reset() between trials
        else:
            if cfg.needs_world:
                from sim.world import PybulletWorld

                parts.world = PybulletWorld(cfg.sim)
            world = parts.world
            if cfg.drive.backend == "can_pybullet":
                parts.drive, parts.clock, parts.can_clock = _can_sim(cfg, world)
            elif cfg.run.clock == "sim":
                from hal.pybullet_backends import SimClock

                parts.clock = SimClock(world)
            elif world is not None:
                parts.clock = RealTimeSimClock(world)
            else:
                parts.clock = WallClock()
            if parts.drive is None:
                parts.drive = _create(cfg.drive, world)
        world, clock = parts.world, parts.clock
        parts.floor = measure_machine_floor(cfg, clock, log)
        parts.drive = _open(parts.drive, f"drive ({cfg.drive.backend})")
        if parts.camera is None:
            if world is not None and cfg.run.clock == "wall" and cfg.camera.backend == "pybullet":
                from robot.render_process import ProcessCamera

                c = cfg.camera.config
                camera = ProcessCamera(world, c.width, c.height, clock.now_ns)
            else:
                camera = _create(cfg.camera, world)
            parts.camera = camera
            parts.camera = _open(camera, f"camera ({cfg.camera.backend})")
            if world is not None and cfg.run.clock == "wall" and cfg.camera.backend != "pybullet":
                parts.camera = RestampedCamera(parts.camera, clock.now_ns)
        else:
            parts.camera = _open(parts.camera, f"camera ({cfg.camera.backend})")
        drive, camera = parts.drive, parts.camera
        truth = can_tap = None
        if cfg.run.record:
            parts.recorder = recorder = _open_recorder(cfg, log)
            _attach_policy(recorder, cfg)
            if world is not None and parts.sim is None:
                truth = world.poses
            if cfg.loop.record_can_frames and hasattr(drive, "tap"):
                from robot.record import CanFrameTap

                can_tap = CanFrameTap(clock.now_ns)
                drive.tap(can_tap)
        recorder = parts.recorder
        parts.safety = safety = SafetyMonitor(cfg.safety)
        parts.loop = loop = ControlLoop(drive, camera, controller, clock, cfg.loop, safety,
                                        perceive=perceiver(cfg), recorder=recorder,
                                        events=_events_of(clock), truth=truth, can_tap=can_tap)
        loop.stats.floor = parts.floor
        if can_tap is not None:  # CAN frames on the recorded time base (trial offsets)
            can_tap.clock = lambda: clock.now_ns() + loop.stamp_offset_ns
        if cfg.loop.pace_helpers and not loop.stats.lockstep:
            for helper in (recorder, drive):
                if hasattr(helper, "pace_with"):
                    helper.pace_with(loop.idle)
        if parts.sim is not None:
            parts.sim.on_exit(lambda why, loop=loop: (log(f"FAULT: {why}; stopping the motors"),
                                                      loop.request_stop(why)))
        if cfg.telemetry.enabled:
            from robot.telemetry import MavlinkLink

            parts.link = link = MavlinkLink(
                cfg.telemetry, safety, clock.now_ns, figures=loop_figures(loop),
                params=telemetry_params(cfg), log=log,
                loop=loop if cfg.run.clock == "wall" else None).start()
            loop.link = link
            where = (f"heartbeat to a ground station listening there (mavproxy.py "
                     f"--master=udp:{cfg.telemetry.url.partition(':')[2]})"
                     if link.kind == "udpout" else "listening")
            log(f"MAVLink {cfg.telemetry.url}: {where}; system {cfg.telemetry.system_id}, "
                f"signing {'on' if cfg.telemetry.key_file else 'OFF'}")
    except BaseException:
        parts.close()
        raise
    return parts


def run_config(cfg, log: Callable[[str], None] | None = None, on_loop=None, controller=None,
               on_trial=None) -> LoopResult:
    """Assemble the loop described by ``cfg`` (a :class:`robot.config.RobotConfig`) and run it.

    Args:
        cfg: the validated config.
        log: where progress lines go (default: stdout).
        on_loop: called with the :class:`robot.loop.ControlLoop` before it runs (tests).
        controller: the controller to run instead of the configured one.
        on_trial: in the simulator, called after each trial with ``(index, outcome, events,
            world)`` (``events``: the simulator's events of the trial).
    """
    from hal.errors import HalError
    from robot.scheduling import apply_helper_priority, apply_realtime

    log = log or _say
    result = LoopResult(record=cfg.run.record)
    previous = {}
    previous_switch = None
    parts = assemble(cfg, log, controller=controller)
    loop, sim, world = parts.loop, parts.sim, parts.world
    try:
        if parts.recorder is not None:
            result.record = str(parts.recorder.path)
        previous = _install_signals(loop, parts.safety, log)
        loop.start()  # the capture thread first: threads inherit the policy set below
        result.notes = apply_realtime(cfg.loop.rt_priority, cfg.loop.cpu)
        result.notes += apply_helper_priority(
            (getattr(parts.recorder, "thread", None), getattr(parts.drive, "rx_thread", None),
             loop.capture_thread), cfg.loop.rt_priority)
        if cfg.run.clock == "wall":
            # A thread holding the GIL (recorder, CAN receive, simulator) hands it to the
            # waking loop thread after at most this long (CPython's default: 5 ms).
            previous_switch = sys.getswitchinterval()
            sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
            result.notes.append(f"GIL switch interval {GIL_SWITCH_INTERVAL_S * 1e3:g} ms")
        for note in result.notes:
            log(note)
        if on_loop is not None:
            on_loop(loop)
        log(f"loop running at {cfg.loop.rate_hz:g} Hz on the {cfg.run.clock} clock "
            f"(drive {cfg.drive.backend}, camera {cfg.camera.backend}, controller "
            f"{cfg.controller.kind}, capture {loop.capture_mode}, "
            f"{'armed' if parts.safety.armed else 'disarmed'})")
        try:
            if cfg.run.clock == "sim" or (world is not None and cfg.run.duration_s == 0):
                _run_trials(cfg, parts, result, log, on_trial)
            else:
                out = loop.run(duration_s=cfg.run.duration_s or None, end_events=())
                result.stopped_by = out["why"]
        except HalError:
            # The simulator process died under the loop (its CAN link failed mid-cycle): the
            # drive has latched the fault; stop as for any other stop condition.
            if sim is None or sim.alive:
                raise
            reported = bool(sim.exit_message)  # the on_exit callback logged it already
            result.stopped_by = sim.describe_exit()
            if not reported:
                log(f"FAULT: {result.stopped_by}; stopping the motors")
    finally:
        parts.close()
        _restore_signals(previous)
        if previous_switch is not None:
            sys.setswitchinterval(previous_switch)
    result.summary = loop.summary()
    return result


def _open_recorder(cfg, log):
    """The run's recorder on a new file of ``[run] record`` (never an existing one), after
    recovering what killed runs left there; the retention rule runs on every new file."""
    from logs import Recorder
    from logs.files import apply_retention, recover_unfinished, resolve_target

    target = resolve_target(cfg.run.record, overwrite=cfg.run.overwrite)
    folder = target.path.parent
    for line in recover_unfinished(folder, target.pattern):
        log(line)
    recorder = None

    def retain(path) -> None:
        protect = tuple(recorder.stats.files) if recorder is not None else ()
        for gone in apply_retention(folder, target.pattern, cfg.run.keep_files,
                                    cfg.run.keep_gib, protect=(*protect, path)):
            log(f"retention (newest {cfg.run.keep_files or 'any number of'} files, "
                f"{cfg.run.keep_gib or 'any'} GiB): deleted {gone}")

    recorder = Recorder(target.path, cfg.recorder, run_config=cfg.raw,
                        seed=getattr(cfg.sim, "seed", None), overwrite=cfg.run.overwrite,
                        metadata={"controller": dataclasses.asdict(cfg.controller)},
                        on_file=retain if target.templated else None)
    log(f"recording to {target.path}")
    return recorder


def _attach_policy(recorder, cfg) -> None:
    """The learned controller's policy file goes into the log: a replay needs no other file."""
    if cfg.controller.kind == "learned":
        recorder.attach(POLICY_ATTACHMENT, Path(cfg.controller.policy).read_bytes(),
                        "application/x-npz")


def _sim_process(cfg, log):
    """The world in a child process: the CAN drive, the camera and the clock that reach it."""
    from hal.can_drive import CanDrive
    from robot.sim_process import SimProcess

    c = cfg.camera.config
    sim = SimProcess(cfg.sim, cfg.drive.config, c.width, c.height)
    try:
        sim.start()
        log(f"simulator process {sim.pid}: pybullet world, simulated CAN nodes and camera; "
            f"CAN through the python-can remote hub {sim.url}")
        return CanDrive(sim.drive_config()), sim.camera(), sim.clock(), sim
    except BaseException:
        sim.close()
        raise


def _log_sim_stats(sim, log) -> None:
    from hal.errors import HalError

    if not sim.alive:
        return
    try:
        st = sim.stats()
    except (HalError, ValueError):
        return
    mean = st["render_total_ms"] / st["frames"] if st["frames"] else float("nan")
    log(f"simulator process: {st['sim_time_s']:.1f} s simulated, {st['frames']} frames "
        f"(render mean {mean:.1f} / max {st['render_max_ms']:.1f} ms), largest catch-up "
        f"{st['max_burst_steps']} physics steps, {st['dropped_s']:.3f} s of wall time dropped")


def _events_of(clock):
    drain = getattr(clock, "drain_events", None)
    if drain is None:
        return None

    def events() -> list[str]:
        return [e[1] if isinstance(e, tuple) else e for e in drain()]

    return events


def perceiver(cfg):
    """The loop's perception: ``perception.extract_features`` with ``[perception]
    calibration`` (None: the loop's default, the simulator's colours)."""
    if not cfg.perception.calibration:
        return None
    from functools import partial

    from perception import extract_features, load_calibration

    return partial(extract_features, calibration=load_calibration(cfg.perception.calibration))


def _run_trials(cfg, parts: Assembly, result: LoopResult, log, on_trial=None) -> None:
    from robot.timing import is_lockstep

    loop, world, clock, recorder = parts.loop, parts.world, parts.clock, parts.recorder
    lockstep = is_lockstep(clock)
    offset = 0

    def stamp() -> int:
        # Lock-step: the world's clock restarts every trial, so stamps get an offset; the
        # wall clock never restarts.
        return offset + world.time_ns if lockstep else clock.now_ns()

    for i in range(cfg.run.trials):
        if loop.stop_requested:
            break
        world.reset()
        clock.drain_events()
        loop.stamp_offset_ns = offset
        if recorder is not None:
            recorder.write("/trial/event", {"event": "start", "trial": i,
                                            "keeper_speed": cfg.sim.keeper_speed}, stamp())
        out = loop.run(duration_s=cfg.run.duration_s or None)
        names = out["events"]
        outcome = out["why"] if out["why"] in ("goal", "timeout", "ball_out") else "abort"
        result.trials += 1
        result.outcomes.append(outcome)
        result.goals += outcome == "goal"
        result.collisions += "collision" in names
        if recorder is not None:
            recorder.write("/trial/event", {"event": "end", "trial": i, "detail": outcome},
                           stamp())
        if on_trial is not None:
            on_trial(i, outcome, names, world)
        if lockstep:
            offset += world.time_ns + 1_000_000
        log(f"trial {i + 1}/{cfg.run.trials}: {outcome}"
            f"{' (collision)' if 'collision' in names else ''}")
    result.stopped_by = loop._stop_why or "trials done"


def loop_figures(loop):
    """A ``figures()`` callable for the MAVLink link: the loop's recent timing, ms."""

    def figures() -> dict[str, float]:
        st = loop.stats
        c = st.compute.values()[-300:]
        j = st.jitter.values()[-300:]
        import numpy as np

        period = loop.config.period_ns
        return {
            "loop_p99ms": float(np.percentile(c, 99)) / 1e6 if len(c) else 0.0,
            "jit_p99ms": float(np.percentile(j, 99)) / 1e6 if len(j) else 0.0,
            "overruns": float(st.overruns),
            "load": float(np.mean(c)) / period if len(c) else 0.0,
            "action": float(loop._action),
            "drops": float(sum(loop.drops().values())),
        }

    return figures


def telemetry_params(cfg) -> dict[str, float]:
    """The read-only MAVLink parameter list: the safety-relevant settings."""
    s = cfg.safety
    return {
        "LOOP_RATE_HZ": cfg.loop.rate_hz,
        "DECISION_S": cfg.loop.decision_period_s,
        "MAX_SPEED_MPS": s.max_speed_mps,
        "MAX_STEER_RAD": s.max_steer_rad,
        "FRAME_TO_S": s.frame_timeout_s,
        "GCS_REQUIRED": float(s.require_gcs),
        "GCS_TO_S": s.gcs_timeout_s,
        "MAX_OVERRUNS": float(s.max_consecutive_overruns),
    }


def _install_signals(loop, safety, log) -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}

    def on_stop(signum, _frame):
        loop.request_stop(signal.Signals(signum).name)

    def on_reset(_signum, _frame):
        safety.local_reset()
        log("e-stop latch cleared by local reset (SIGUSR1)")

    for sig, handler in ((signal.SIGINT, on_stop), (signal.SIGTERM, on_stop),
                         (signal.SIGUSR1, on_reset)):
        previous[sig] = signal.signal(sig, handler)
    return previous


def _restore_signals(previous: dict) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
