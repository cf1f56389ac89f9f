"""The robot's configuration: one TOML file -> frozen dataclasses, every key checked.

Layout (see ``configs/*.toml``)::

    [run]        clock = "sim" | "wall", trials, duration_s, record
    [loop]       robot.loop.LoopConfig
    [safety]     robot.safety.SafetyConfig
    [drive]      backend = "pybullet" | "can" | "fake" | "can_pybullet" (hal.registry), then
                 the backend's own <Class>Config keys (e.g. hal.can_drive.CanDriveConfig)
    [camera]     backend = "pybullet" | "opencv" | "fake" | "replay", then its config keys
    [controller] kind = "scripted" | "learned" | "explore", policy = PATH (learned), scripted
                 gains, explore settings (robot.rule_controllers.ExploreControllerConfig)
    [telemetry]  robot.telemetry.TelemetryConfig
    [perception] calibration = FILE (``soccerbot calibrate``; default: the simulator's colours)
    [recorder]   logs.RecorderConfig (image format, chunk size, queues) of ``--record``
    [sim]        sim.world.WorldConfig (only with clock = "sim" or a pybullet backend), and
                 process = true | false: on the wall clock, the world, its simulated CAN nodes
                 and the camera run in a child process (robot.sim_process), as on the robot

Unknown tables and keys are rejected, values type-checked and validated by each dataclass;
every error is a :class:`hal.errors.ConfigError` whose message names the key. Relative paths
in the file (``controller.policy``, ``telemetry.key_file``, ``run.record``,
``perception.calibration``) are relative to the file's folder.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hal.config import config_from_mapping, load_toml
from hal.errors import ConfigError
from hal.registry import BACKENDS, load_backend, needs_world
from logs.recorder import RecorderConfig
from robot.loop import LoopConfig
from robot.rule_controllers import ExploreControllerConfig, ScriptedControllerConfig
from robot.safety import SafetyConfig
from robot.telemetry import TelemetryConfig


@dataclass(frozen=True, slots=True)
class RunConfig:
    """Attributes:
        clock: ``"sim"`` (lock-step with the pybullet world) or ``"wall"``.
        trials: trials to run in the simulator (each until goal, ball out or time-out).
        duration_s: stop after this long (0 = until a signal or the trials are done).
        record: where to record ("" = no recording): a folder or a name template
            (``run-{start:%Y%m%dT%H%M%S}.mcap``) for a new file per run, or a file name,
            refused when it exists unless ``overwrite`` (:func:`logs.files.resolve_target`).
        overwrite: let ``record`` replace an existing file.
        keep_files: keep at most this many log files of a folder/template target, deleting
            the oldest at start-up and at each new file (0 = no limit).
        keep_gib: keep at most this many GiB of them (0 = no limit).
        floor_s: on the wall clock, run an empty loop at the loop's rate this long before
            the loop starts, to print the loop's period jitter beside this machine's floor
            (0 = do not measure).
    """

    clock: str = "sim"
    trials: int = 1
    duration_s: float = 0.0
    record: str = ""
    overwrite: bool = False
    keep_files: int = 0
    keep_gib: float = 0.0
    floor_s: float = 2.0

    def __post_init__(self) -> None:
        if self.clock not in ("sim", "wall"):
            raise ValueError(f"clock must be 'sim' or 'wall', got {self.clock!r}")
        if self.trials < 1:
            raise ValueError(f"trials must be >= 1, got {self.trials}")
        if not (math.isfinite(self.duration_s) and self.duration_s >= 0):
            raise ValueError(f"duration_s must be >= 0, got {self.duration_s}")
        if not (math.isfinite(self.floor_s) and 0 <= self.floor_s <= 600):
            raise ValueError(f"floor_s must be in [0, 600] s, got {self.floor_s}")
        if self.keep_files < 0 or not (math.isfinite(self.keep_gib) and self.keep_gib >= 0):
            raise ValueError(f"keep_files and keep_gib must be >= 0 (0 = no limit), got "
                             f"{self.keep_files} and {self.keep_gib}")


CONTROLLER_KINDS = ("scripted", "learned", "explore")


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Attributes:
        kind: ``"scripted"`` (robot.rule_controllers.ScriptedController), ``"learned"``, or
            ``"explore"`` (robot.rule_controllers.ExploreController: random actions held for
            random durations, to record data for identification).
        policy: policy file for ``"learned"`` (learning.controller.LearnedController.load).
        scripted: gains of the scripted controller.
        explore: settings of the exploring controller.
    """

    kind: str = "scripted"
    policy: str = ""
    scripted: ScriptedControllerConfig = field(default_factory=ScriptedControllerConfig)
    explore: ExploreControllerConfig = field(default_factory=ExploreControllerConfig)

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLER_KINDS:
            raise ValueError(f"kind must be one of {', '.join(map(repr, CONTROLLER_KINDS))}, "
                             f"got {self.kind!r}")
        if self.kind == "learned" and not self.policy:
            raise ValueError("kind = 'learned' needs policy = PATH of a trained policy")


@dataclass(frozen=True, slots=True)
class PerceptionConfig:
    """Attributes:
        calibration: colour calibration file (``soccerbot calibrate``); "" = the simulator's
            colours (``perception/data/colors.json``).
    """

    calibration: str = ""


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """A chosen backend and its own config object.

    Attributes:
        backend: registry name.
        target: ``"module:Class"`` it resolves to.
        config: the backend's ``<Class>Config`` instance.
        kind: ``"drive"`` or ``"camera"``.
    """

    backend: str
    target: str
    config: Any
    kind: str = "drive"


@dataclass(frozen=True, slots=True)
class RobotConfig:
    run: RunConfig
    loop: LoopConfig
    safety: SafetyConfig
    drive: DeviceConfig
    camera: DeviceConfig
    controller: ControllerConfig
    telemetry: TelemetryConfig
    sim: Any  # sim.world.WorldConfig or None
    source: str = ""
    raw: dict = field(default_factory=dict, repr=False)
    #: ``[sim] process``: the world in a child process (robot.sim_process.SimProcess)
    sim_process: bool = False
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    #: ``[recorder]``: the recorder's settings (logs.RecorderConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)

    @property
    def needs_world(self) -> bool:
        return (self.run.clock == "sim" or needs_world("drive", self.drive.backend)
                or needs_world("camera", self.camera.backend))


TABLES = ("run", "loop", "safety", "drive", "camera", "controller", "telemetry", "sim",
          "perception", "recorder")


def _device(kind: str, table: dict) -> DeviceConfig:
    if not isinstance(table, dict) or "backend" not in table:
        raise ConfigError(f"[{kind}] needs backend = NAME (e.g. {sorted(BACKENDS[kind])})")
    table = dict(table)
    name = table.pop("backend")
    if not isinstance(name, str):
        raise ConfigError(f"{kind}.backend must be a string, got {name!r}")
    if name not in BACKENDS[kind]:
        raise ConfigError(f"[{kind}] backend = {name!r} is unknown; valid: "
                          f"{', '.join(sorted(BACKENDS[kind]))}")
    target = BACKENDS[kind][name]
    cls = load_backend(kind, name)
    cfg_cls = getattr(importlib.import_module(cls.__module__), cls.__name__ + "Config", None)
    if cfg_cls is None:
        if table:
            raise ConfigError(f"[{kind}] backend {name!r} takes no options; remove "
                              f"{', '.join(sorted(table))}")
        return DeviceConfig(name, target, None, kind)
    config = config_from_mapping(cfg_cls, table, where=kind)
    if name == "can_pybullet" and config.interface != "virtual":
        raise ConfigError(f"drive.interface must be 'virtual' for backend 'can_pybullet' (the "
                          f"simulated nodes run in this process), got {config.interface!r}")
    return DeviceConfig(name, target, config, kind)


def _resolve(path: str, base: Path) -> str:
    if not path:
        return path
    p = Path(path).expanduser()
    return str(p if p.is_absolute() else (base / p))


def _perception(table: Any, base: Path) -> PerceptionConfig:
    """``[perception]``, its calibration file read now (a bad file stops before the robot
    starts)."""
    from perception.calibration import load_calibration

    cfg = config_from_mapping(PerceptionConfig, table, where="perception")
    cfg = dataclasses.replace(cfg, calibration=_resolve(cfg.calibration, base))
    if cfg.calibration:
        try:
            load_calibration(cfg.calibration)
        except (OSError, ValueError) as err:
            raise ConfigError(f"[perception] calibration: {err}") from err
    return cfg


def config_from_dict(data: dict, base_dir: str | Path = ".", source: str = "") -> RobotConfig:
    """Build a :class:`RobotConfig` from a parsed TOML mapping (see the module docstring)."""
    unknown = sorted(set(data) - set(TABLES))
    if unknown:
        raise ConfigError(f"unknown table(s) {', '.join('[' + u + ']' for u in unknown)}; "
                          f"valid tables: {', '.join('[' + t + ']' for t in TABLES)}")
    base = Path(base_dir)
    run = config_from_mapping(RunConfig, data.get("run", {}), where="run")
    # A trailing separator says "a folder": keep it (Path() would drop it).
    record = _resolve(run.record, base)
    if run.record.endswith(("/", os.sep)) and not record.endswith(os.sep):
        record += os.sep
    run = dataclasses.replace(run, record=record)
    loop = config_from_mapping(LoopConfig, data.get("loop", {}), where="loop")
    safety = config_from_mapping(SafetyConfig, data.get("safety", {}), where="safety")
    controller = config_from_mapping(ControllerConfig, data.get("controller", {}),
                                     where="controller")
    controller = dataclasses.replace(controller, policy=_resolve(controller.policy, base))
    telemetry = config_from_mapping(TelemetryConfig, data.get("telemetry", {}),
                                    where="telemetry")
    telemetry = dataclasses.replace(telemetry, key_file=_resolve(telemetry.key_file, base))
    drive = _device("drive", data.get("drive", {}))
    camera = _device("camera", data.get("camera", {}))
    sim = None
    recorder = config_from_mapping(RecorderConfig, data.get("recorder", {}), where="recorder")
    cfg = RobotConfig(run, loop, safety, drive, camera, controller, telemetry, None, source, data,
                      perception=_perception(data.get("perception", {}), base),
                      recorder=recorder)
    if cfg.needs_world or "sim" in data:
        try:
            from sim.world import WorldConfig

            # sim.world imports pybullet only when a world is built (maybe in a child
            # process): look for it now, so that its absence is this one-line error.
            if cfg.needs_world and importlib.util.find_spec("pybullet") is None:
                raise ModuleNotFoundError("No module named 'pybullet'", name="pybullet")
        except ModuleNotFoundError as err:
            raise ConfigError(f"this config needs the simulator ({err.name} is missing); "
                              "install the 'sim' extra: pip install 'soccerbot[sim]'") from err
        table = data.get("sim", {})
        table = dict(table) if isinstance(table, dict) else table
        process = table.pop("process", False) if isinstance(table, dict) else False
        sim = config_from_mapping(WorldConfig, table, where="sim")
        _check_process(process, cfg)
        cfg = dataclasses.replace(cfg, sim_process=process)
    elif run.clock == "wall" and "sim" in data:
        raise ConfigError("[sim] is set but nothing uses the simulator; remove it")
    return dataclasses.replace(cfg, sim=sim)


def _check_process(process, cfg: RobotConfig) -> None:
    """``[sim] process``: a bool, and only where the loop can reach a world elsewhere."""
    if not isinstance(process, bool):
        raise ConfigError(f"sim.process must be true or false, got {process!r}")
    if not process:
        return
    if cfg.run.clock != "wall":
        raise ConfigError("sim.process = true needs [run] clock = \"wall\" (the child steps "
                          "the world in real time; lock-step runs step it in this process)")
    if cfg.drive.backend != "can_pybullet":
        raise ConfigError(f"sim.process = true needs [drive] backend = \"can_pybullet\" (the "
                          f"loop reaches the simulated motor controllers over CAN), got "
                          f"{cfg.drive.backend!r}")
    if cfg.camera.backend != "pybullet":
        raise ConfigError(f"sim.process = true needs [camera] backend = \"pybullet\" (the "
                          f"child renders the world), got {cfg.camera.backend!r}")


def load_config(path: str | Path) -> RobotConfig:
    """Read and validate a robot config file.

    Raises:
        ConfigError: missing or malformed file, unknown table or key, bad value (names it).
    """
    path = Path(path)
    return config_from_dict(load_toml(path), path.parent, str(path))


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
