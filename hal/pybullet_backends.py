"""pybullet backends: the learner's drive and camera in :class:`sim.world.PybulletWorld`, and a
lock-step simulated clock.

Who steps the world: **only the clock.** ``PybulletDrive.write`` sets joint motor targets and
returns at once; ``PybulletCamera.read`` renders the world as it is; neither advances time.
``SimClock.sleep_until(t)`` steps the world until its simulated time reaches ``t``, so a
control loop that takes its clock as an argument runs in lock-step with the physics, as fast
as the CPU allows::

    world = PybulletWorld(WorldConfig(keeper_speed=0.5))
    clock = SimClock(world)
    with PybulletDrive(world=world) as drive, PybulletCamera(world=world) as cam:
        drive.activate()
        t = clock.time_ns()
        while ...:
            frame = cam.read(); drive.write(cmd)
            t += period_ns; clock.sleep_until(t)

When ``world`` is None, the backends use the one shared world of
:func:`sim.world.default_world` (created on first use with ``WorldConfig()`` defaults). A
backend never closes the world it was given or the shared one; whoever created a world
closes it (``sim.world.close_default_world()`` for the shared one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hal.base import DriveBase, LifecycleBase
from hal.errors import DeviceNotConnectedError
from hal.types import DriveCommand, DriveLimits, DriveState, Frame, WheelState
from sim.camera import DEFAULT_CAMERA
from sim.world import PybulletWorld, default_world
from spec.field import MODULE_STEER_LIMIT_RAD
from spec.kinematics import MODULE_SPEED_LIMIT_MPS


def _world_or_default(world: PybulletWorld | None) -> PybulletWorld:
    return world if world is not None else default_world()


@dataclass(frozen=True, slots=True)
class PybulletDriveConfig:
    """Config of :class:`PybulletDrive`.

    Attributes:
        max_speed_mps: rim-speed limit the drive clips to (default: the fastest wheel of
            any of the 7 actions, :data:`MODULE_SPEED_LIMIT_MPS`).
        max_steer_rad: steering limit the drive clips to (at most the joints'
            ``MODULE_STEER_LIMIT_RAD``).
    """

    max_speed_mps: float = MODULE_SPEED_LIMIT_MPS
    max_steer_rad: float = MODULE_STEER_LIMIT_RAD

    def __post_init__(self) -> None:
        DriveLimits(self.max_speed_mps, self.max_steer_rad)  # validates
        if self.max_steer_rad > MODULE_STEER_LIMIT_RAD + 1e-12:
            raise ValueError(f"max_steer_rad {self.max_steer_rad} exceeds the steering joints' "
                             f"limit {MODULE_STEER_LIMIT_RAD}")


class PybulletDrive(DriveBase):
    """The learner's four wheel modules in the pybullet world.

    ``write`` sets the steering joints' position targets and the wheel joints' velocity
    targets (see :meth:`sim.world.PybulletWorld.apply_module_command`); ``read`` measures the
    joints. Stamps are the world's simulated time. Deactivating or closing stops the wheels
    (steering held).

    Args:
        config: limits; defaults to ``PybulletDriveConfig()``.
        world: the world to drive; None = the shared default world.
    """

    robot = "learner"

    def __init__(self, config: PybulletDriveConfig | None = None,
                 world: PybulletWorld | None = None) -> None:
        self.config = config or PybulletDriveConfig()
        super().__init__(DriveLimits(self.config.max_speed_mps, self.config.max_steer_rad))
        self._world_arg = world
        self.world: PybulletWorld | None = None

    def _configure(self) -> None:
        self.world = _world_or_default(self._world_arg)
        if self.world.closed:
            raise DeviceNotConnectedError("the pybullet world is closed; create a new one")

    def _write(self, applied: DriveCommand) -> None:
        assert self.world is not None
        self.world.apply_module_command(self.robot, applied.speeds(), applied.steers())

    def _stop_wheels(self) -> None:
        if self.world is not None and not self.world.closed:
            _, steer = self.world.module_targets(self.robot)
            self.world.apply_module_command(self.robot, np.zeros(4), steer)
        self._last_applied = DriveCommand.stop(tuple(float(s) for s in self._last_applied.steers()))

    def _deactivate(self) -> None:
        self._stop_wheels()

    def _close(self) -> None:
        self._stop_wheels()

    def _read(self) -> DriveState:
        world = self.world
        if world is None or world.closed:
            raise DeviceNotConnectedError("the pybullet world is closed; create a new one")
        speed, steer = world.module_states(self.robot)
        t = world.time_ns
        modules = tuple(WheelState(float(v), float(s), t, t) for v, s in zip(speed, steer))
        return DriveState(modules, t, (), self.is_active)


@dataclass(frozen=True, slots=True)
class PybulletCameraConfig:
    """Config of :class:`PybulletCamera`.

    Attributes:
        width, height: image size in pixels (the camera model's field of view and mounting
            are kept; see ``sim.camera.CameraModel.with_resolution``).
    """

    width: int = DEFAULT_CAMERA.width
    height: int = DEFAULT_CAMERA.height

    def __post_init__(self) -> None:
        DEFAULT_CAMERA.with_resolution(self.width, self.height)  # validates


class PybulletCamera(LifecycleBase):
    """The learner's camera: TinyRenderer in DIRECT mode, from ``sim.camera.DEFAULT_CAMERA``.

    ``read()`` renders the world at its current simulated time (it does not step it); the
    frame's stamp is the world's ``time_ns``, and ``seq`` counts frames from 0.

    Args:
        config: resolution; defaults to 320x240.
        world: the world to look at; None = the shared default world.
    """

    def __init__(self, config: PybulletCameraConfig | None = None,
                 world: PybulletWorld | None = None) -> None:
        super().__init__()
        self.config = config or PybulletCameraConfig()
        self.camera = DEFAULT_CAMERA.with_resolution(self.config.width, self.config.height)
        self._world_arg = world
        self.world: PybulletWorld | None = None
        self._seq = -1

    def _configure(self) -> None:
        self.world = _world_or_default(self._world_arg)
        if self.world.closed:
            raise DeviceNotConnectedError("the pybullet world is closed; create a new one")

    def read(self) -> Frame:
        self._require_configured("read")
        world = self.world
        if world is None or world.closed:
            raise DeviceNotConnectedError("the pybullet world is closed; create a new one")
        image = world.render(self.camera)
        self._seq += 1
        return Frame(image, world.time_ns, self._seq)


class SimClock:
    """Lock-step simulated clock over a :class:`~sim.world.PybulletWorld`.

    ``time_ns()`` is the world's simulated time; ``sleep_until(t)`` steps the world (whole
    physics steps) until its time is at least ``t`` and returns at once in wall time. Events
    the world reports while stepping collect in :attr:`events` (``(stamp_ns, name)``) until
    :meth:`drain_events`.
    """

    def __init__(self, world: PybulletWorld | None = None) -> None:
        self.world = _world_or_default(world)
        self.events: list[tuple[int, str]] = []

    def time_ns(self) -> int:
        return self.world.time_ns

    now_ns = time_ns
    monotonic_ns = time_ns

    def sleep_until(self, deadline_ns: int) -> list[str]:
        """Step the world until ``time_ns() >= deadline_ns``; returns the events seen."""
        now = self.world.time_ns
        if deadline_ns <= now:
            return []
        step_ns = self.world.config.physics_step_s * 1e9
        n = max(1, math.ceil((deadline_ns - now) / step_ns - 1e-6))
        before = len(self.world.event_log)
        names = self.world.step(n * self.world.config.physics_step_s)
        self.events.extend(self.world.event_log[before:])
        return names

    def sleep(self, seconds: float) -> list[str]:
        """Step the world by ``seconds`` of simulated time."""
        if not (seconds >= 0 and math.isfinite(seconds)):
            raise ValueError(f"sleep() needs a finite, non-negative duration, got {seconds}")
        return self.sleep_until(self.world.time_ns + round(seconds * 1e9))

    def drain_events(self) -> list[tuple[int, str]]:
        """The events collected since the last drain, oldest first."""
        out, self.events = self.events, []
        return out
