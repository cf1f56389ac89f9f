"""``soccerbot run``: the control loop on the configured drive, camera and controller.

    soccerbot run --config configs/sim.toml [--record FILE] [--trials N]
                  [--controller scripted|explore|PATH] [--duration S]
                  [--telemetry udpout:HOST:PORT|udpin:HOST:PORT] [--key-file FILE]

``--controller explore`` drives the paper's exploration for identification (random actions
held for random durations, :class:`robot.controllers.ExploreController`); in the simulator it
also puts the keeper at full speed, as identification wants. Record it and hand the log to
``soccerbot identify``.

With ``[run] clock = "sim"`` it runs trials in lock-step with the pybullet world and prints
the success and collision rates; with ``clock = "wall"`` it runs on the wall clock until
SIGINT/SIGTERM (or ``--duration``). Either way it prints the loop's timing figures.
With ``clock = "wall"`` and ``[sim] process = true`` the world, its simulated CAN nodes and
the camera run in a child process (:mod:`robot.sim_process`) and this process holds only
what it holds on the robot: the loop, the CAN drive, the capture thread, the recorder and the
telemetry link.

Signals: SIGINT/SIGTERM end the loop within one cycle; then the motors are stopped, the
drive deactivated and closed, the recording finished, and the program exits with 0.
SIGUSR1 is the local reset of the e-stop latch (on the robot: ``systemctl kill -s USR1
soccerbot``); the ground station cannot clear it.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

from hal.errors import ConfigError

#: CPython's GIL switch interval while the loop runs on the wall clock, s.
GIL_SWITCH_INTERVAL_S = 0.0005
#: name of the policy file attached to a log of a learned controller's run
POLICY_ATTACHMENT = "policy.npz"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the control loop from a config file")
    p.add_argument("--config", required=True, help="robot config (TOML), e.g. configs/sim.toml")
    p.add_argument("--record", default=None,
                   help="record an MCAP log: a folder or a name template such as "
                        "'logs/run-{start:%%Y%%m%%dT%%H%%M%%S}.mcap' (a new file per run), or "
                        "a file name (refused if it exists)")
    p.add_argument("--overwrite", action="store_true",
                   help="let --record FILE replace an existing file")
    p.add_argument("--keep-files", type=int, default=None, metavar="N",
                   help="keep the newest N logs of the --record folder/template")
    p.add_argument("--keep-gib", type=float, default=None, metavar="G",
                   help="keep the newest G GiB of logs of the --record folder/template")
    p.add_argument("--trials", type=int, default=None, help="trials to run (simulator)")
    p.add_argument("--controller", default=None,
                   help="'scripted', 'explore' (random actions for identification; keeper at "
                        "full speed in the simulator), or the path of a trained policy file")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds of loop time (0 = no limit)")
    p.add_argument("--telemetry", default=None, metavar="URL",
                   help="turn the MAVLink link on: udpout:HOST:PORT (send to a ground station "
                        "listening there) or udpin:HOST:PORT (listen)")
    p.add_argument("--key-file", default=None, metavar="FILE",
                   help="MAVLink signing passphrase file (mode 600) for the link")
    p.set_defaults(func=run)


@dataclass
class RunResult:
    """What a run did.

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


def apply_overrides(cfg, record=None, trials=None, controller=None, duration=None,
                    telemetry=None, key_file=None, overwrite=None, keep_files=None,
                    keep_gib=None):
    """The config with the command-line overrides applied (validated again)."""
    given = {"trials": trials, "duration_s": duration, "record": record,
             "overwrite": overwrite, "keep_files": keep_files, "keep_gib": keep_gib}
    tel = cfg.telemetry
    try:
        run = dataclasses.replace(cfg.run, **{k: v for k, v in given.items() if v is not None})
        if telemetry is not None or key_file is not None:
            tel = dataclasses.replace(
                tel, enabled=tel.enabled or telemetry is not None,
                url=telemetry if telemetry is not None else tel.url,
                key_file=str(Path(key_file).expanduser()) if key_file is not None
                else tel.key_file)
    except ValueError as err:
        raise ConfigError(f"command line: {err}") from err
    ctl = cfg.controller
    if controller in ("scripted", "explore"):
        ctl = dataclasses.replace(ctl, kind=controller, policy="")
    elif controller is not None:
        ctl = dataclasses.replace(ctl, kind="learned", policy=controller)
    sim = cfg.sim
    if ctl.kind == "explore" and sim is not None:
        sim = dataclasses.replace(sim, keeper_speed=1.0)  # identification: keeper at full speed
    return dataclasses.replace(cfg, run=run, controller=ctl, sim=sim, telemetry=tel)


def build_controller(cfg):
    """The configured controller; a missing policy file is a :class:`ConfigError`."""
    from robot.controllers import ExploreController, ScriptedController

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


def _create(device, kind: str, world, extra: dict | None = None):
    module_name, _, class_name = device.target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    kwargs = dict(extra or {})
    if world is not None and device.backend in ("pybullet", "can_pybullet"):
        kwargs["world"] = world
    return cls(device.config, **kwargs) if device.config is not None else cls(**kwargs)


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


def run_config(cfg, log=None, on_loop=None) -> RunResult:
    """Run the loop described by ``cfg`` (a :class:`robot.config.RobotConfig`).

    Args:
        cfg: the validated config.
        log: where progress lines go.
        on_loop: called with the :class:`robot.loop.ControlLoop` before it runs (tests).
    """
    from hal.errors import HalError
    from robot.loop import ControlLoop
    from robot.safety import SafetyMonitor
    from robot.scheduling import apply_helper_priority, apply_realtime
    from robot.timing import RealTimeSimClock, RestampedCamera, WallClock

    if log is None:
        def log(line: str) -> None:
            print(line, flush=True)
    result = RunResult(record=cfg.run.record)
    controller = build_controller(cfg)
    if cfg.telemetry.enabled and cfg.telemetry.key_file:
        from robot.telemetry import load_key

        load_key(cfg.telemetry.key_file)  # a bad key file stops the run before anything opens
    world = clock = drive = camera = recorder = link = can_clock = sim = None
    loop = None
    previous = {}
    previous_switch = None
    try:
        if cfg.sim_process:
            drive, camera, clock, sim = _sim_process(cfg, log)
            world = sim  # reset() between trials
        else:
            if cfg.needs_world:
                from sim.world import PybulletWorld

                world = PybulletWorld(cfg.sim)
            if cfg.drive.backend == "can_pybullet":
                drive, clock, can_clock = _can_sim(cfg, world)
            elif cfg.run.clock == "sim":
                from hal.pybullet_backends import SimClock

                clock = SimClock(world)
            elif world is not None:
                clock = RealTimeSimClock(world)
            else:
                clock = WallClock()
            if drive is None:
                drive = _create(cfg.drive, "drive", world)
        floor = _measure_floor(cfg, clock, log)
        drive = _open(drive, f"drive ({cfg.drive.backend})")
        if camera is None:
            if world is not None and cfg.run.clock == "wall" and cfg.camera.backend == "pybullet":
                from robot.render_process import ProcessCamera

                c = cfg.camera.config
                camera = ProcessCamera(world, c.width, c.height, clock.now_ns)
            else:
                camera = _create(cfg.camera, "camera", world)
            camera = _open(camera, f"camera ({cfg.camera.backend})")
            if world is not None and cfg.run.clock == "wall" and cfg.camera.backend != "pybullet":
                camera = RestampedCamera(camera, clock.now_ns)
        else:
            camera = _open(camera, f"camera ({cfg.camera.backend})")
        truth = can_tap = None
        if cfg.run.record:
            recorder = _open_recorder(cfg, log)
            result.record = str(recorder.path)
            _attach_policy(recorder, cfg)
            if world is not None and sim is None:
                truth = world.poses
            if cfg.loop.record_can_frames and hasattr(drive, "tap"):
                from robot.record import CanFrameTap

                can_tap = CanFrameTap(clock.now_ns)
                drive.tap(can_tap)
        safety = SafetyMonitor(cfg.safety)
        loop = ControlLoop(drive, camera, controller, clock, cfg.loop, safety,
                           perceive=perceiver(cfg), recorder=recorder, events=_events_of(clock),
                           truth=truth, can_tap=can_tap)
        loop.stats.floor = floor
        if can_tap is not None:  # CAN frames on the recorded time base (trial offsets)
            can_tap.clock = lambda: clock.now_ns() + loop.stamp_offset_ns
        if cfg.loop.pace_helpers and not loop.stats.lockstep:
            for helper in (recorder, drive):
                if hasattr(helper, "pace_with"):
                    helper.pace_with(loop.idle)
        if sim is not None:
            sim.on_exit(lambda why, loop=loop: (log(f"FAULT: {why}; stopping the motors"),
                                                loop.request_stop(why)))
        if cfg.telemetry.enabled:
            from robot.telemetry import MavlinkLink

            link = MavlinkLink(cfg.telemetry, safety, clock.now_ns, figures=loop_figures(loop),
                               params=telemetry_params(cfg), log=log,
                               loop=loop if cfg.run.clock == "wall" else None).start()
            loop.link = link
            where = (f"heartbeat to a ground station listening there (mavproxy.py "
                     f"--master=udp:{cfg.telemetry.url.partition(':')[2]})"
                     if link.kind == "udpout" else "listening")
            log(f"MAVLink {cfg.telemetry.url}: {where}; system {cfg.telemetry.system_id}, "
                f"signing {'on' if cfg.telemetry.key_file else 'OFF'}")
        previous = _install_signals(loop, safety, log)
        loop.start()  # the capture thread first: threads inherit the policy set below
        result.notes = apply_realtime(cfg.loop.rt_priority, cfg.loop.cpu)
        result.notes += apply_helper_priority(
            (getattr(recorder, "thread", None), getattr(drive, "rx_thread", None),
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
            f"{'armed' if safety.armed else 'disarmed'})")
        try:
            if cfg.run.clock == "sim" or (world is not None and cfg.run.duration_s == 0):
                _run_trials(cfg, loop, world, clock, recorder, result, log)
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
        if loop is not None:
            loop.shutdown()
        for dev in (drive, camera):
            if dev is not None:
                dev.close()
        if can_clock is not None:
            can_clock.close()
        if link is not None:
            link.close()
        if recorder is not None:
            stats = recorder.finish()
            log(f"recording finished: {recorder.path} ({stats.written} messages, "
                f"{stats.dropped} dropped)")
        if sim is not None:
            _log_sim_stats(sim, log)
            sim.close()
        elif world is not None:
            world.close()
        _restore_signals(previous)
        if previous_switch is not None:
            sys.setswitchinterval(previous_switch)
    if loop is not None:
        result.summary = loop.summary()
    return result


def _measure_floor(cfg, clock, log) -> dict | None:
    """On the wall clock: the jitter of an empty loop at the loop's rate, before the devices
    are opened (their threads are not running yet; a simulator child already is), with the
    loop thread's real-time priority and pinning when they are permitted (then restored, so
    that the threads started next do not inherit them)."""
    import os

    from robot.scheduling import apply_realtime
    from robot.timing import is_lockstep, measure_floor

    if is_lockstep(clock) or cfg.run.floor_s <= 0:
        return None
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    notes = apply_realtime(cfg.loop.rt_priority, cfg.loop.cpu)
    try:
        floor = measure_floor(cfg.loop.rate_hz, cfg.run.floor_s)
    finally:
        if cfg.loop.rt_priority > 0 and hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        if affinity is not None and cfg.loop.cpu >= 0:
            os.sched_setaffinity(0, affinity)
    how = "; ".join(n for n in notes if "not applied" not in n) or "normal priority"
    log(f"machine floor (an empty {cfg.loop.rate_hz:g} Hz loop, {cfg.run.floor_s:g} s, {how}): "
        f"period jitter median {floor['median']:.3f} / p99 {floor['p99']:.3f} ms")
    floor["scheduling"] = how
    return floor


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


def _run_trials(cfg, loop, world, clock, recorder, result: RunResult, log) -> None:
    from robot.timing import is_lockstep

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


def run(args: argparse.Namespace) -> int:
    from logs.errors import LogError
    from robot.config import load_config
    from robot.timing import format_summary

    cfg = apply_overrides(load_config(args.config), args.record, args.trials, args.controller,
                          args.duration, args.telemetry, args.key_file, args.overwrite or None,
                          args.keep_files, args.keep_gib)
    try:
        result = run_config(cfg)
    except LogError as err:  # the --record target (exists, bad template, cannot be created)
        print(f"soccerbot run: error: {err}", file=sys.stderr)
        return 2
    if result.trials:
        n = result.trials
        print(f"trials {n}: goals {result.goals} ({100 * result.goals / n:.0f} %), "
              f"collisions {result.collisions} ({100 * result.collisions / n:.0f} %)")
    print(format_summary(result.summary))
    print(f"stopped by: {result.stopped_by}; motors stopped, drive deactivated")
    if result.record:
        print(f"MCAP log: {result.record}")
    sys.stdout.flush()
    return 0
