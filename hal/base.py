"""Base classes that do the lifecycle bookkeeping and the command checks once for all backends.

A backend overrides only the underscore hooks (``_configure``, ``_activate``, ``_write``, ...),
in the way python-can's ``BusABC`` backends override ``_recv_internal``: the public methods
handle state checks, idempotence, clipping and NaN refusal.
"""

from __future__ import annotations

import abc

from hal.errors import DeviceNotActiveError, DeviceNotConnectedError, InvalidCommandError
from hal.types import DriveCommand, DriveLimits, DriveState, WheelCommand

UNCONFIGURED, CONFIGURED, ACTIVE, CLOSED = "unconfigured", "configured", "active", "closed"


class LifecycleBase:
    """Idempotent configure/activate/deactivate/close state machine with context manager."""

    def __init__(self) -> None:
        self._state = UNCONFIGURED

    @property
    def state(self) -> str:
        return self._state

    @property
    def is_configured(self) -> bool:
        return self._state in (CONFIGURED, ACTIVE)

    @property
    def is_active(self) -> bool:
        return self._state == ACTIVE

    def configure(self) -> None:
        if self._state in (CONFIGURED, ACTIVE):
            return
        if self._state == CLOSED:
            raise DeviceNotConnectedError(
                f"{type(self).__name__} is closed; create a new instance to use it again"
            )
        self._configure()
        self._state = CONFIGURED

    def activate(self) -> None:
        if self._state == ACTIVE:
            return
        if self._state != CONFIGURED:
            raise DeviceNotConnectedError(
                f"{type(self).__name__}.activate() needs configure() first (state: {self._state})"
            )
        self._activate()
        self._state = ACTIVE

    def deactivate(self) -> None:
        if self._state != ACTIVE:
            return
        try:
            self._deactivate()
        finally:
            self._state = CONFIGURED

    def close(self) -> None:
        if self._state == CLOSED:
            return
        try:
            if self._state == ACTIVE:
                self.deactivate()
        finally:
            try:
                if self._state != UNCONFIGURED:
                    self._close()
            finally:
                self._state = CLOSED

    def __enter__(self):
        self.configure()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _require_configured(self, what: str) -> None:
        if not self.is_configured:
            raise DeviceNotConnectedError(
                f"{type(self).__name__}.{what}() needs configure() first (state: {self._state})"
            )

    # Hooks for backends.
    def _configure(self) -> None:
        pass

    def _activate(self) -> None:
        pass

    def _deactivate(self) -> None:
        pass

    def _close(self) -> None:
        pass


def clip_command(command: DriveCommand, limits: DriveLimits) -> DriveCommand:
    """Clip every module's speed and steering angle to ``limits``. Pure."""
    vmax, smax = limits.max_speed_mps, limits.max_steer_rad
    return DriveCommand(
        tuple(  # type: ignore[arg-type]
            WheelCommand(
                min(max(m.speed_mps, -vmax), vmax),
                min(max(m.steer_rad, -smax), smax),
            )
            for m in command.modules
        )
    )


class DriveBase(LifecycleBase, abc.ABC):
    """Base of every drive backend.

    ``write()`` refuses non-finite commands (stopping the drive first), clips to ``limits``,
    and passes the applied command to ``_write``. ``stop()`` is safe in any state.
    Backends implement ``_write(applied)``, ``_read() -> DriveState`` and the lifecycle hooks;
    ``_deactivate`` and ``_close`` must leave the motors stopped.
    """

    def __init__(self, limits: DriveLimits) -> None:
        super().__init__()
        self.limits = limits
        self._last_applied = DriveCommand.stop()

    @property
    def last_applied(self) -> DriveCommand:
        return self._last_applied

    def write(self, command: DriveCommand) -> DriveCommand:
        if not isinstance(command, DriveCommand):
            raise TypeError(f"write() takes a DriveCommand, got {type(command).__name__}")
        if not command.is_finite():
            self.stop()
            raise InvalidCommandError(
                f"drive command holds NaN or inf ({command}); the drive was stopped. "
                "Check the controller that produced it."
            )
        if not self.is_active:
            raise DeviceNotActiveError(
                f"{type(self).__name__}.write() needs activate() first (state: {self.state}); "
                "motion is only enabled on an active drive"
            )
        applied = clip_command(command, self.limits)
        self._write(applied)
        self._last_applied = applied
        return applied

    def stop(self) -> None:
        """Zero speed, steering held where it was; never raises for a lifecycle reason."""
        held = self._last_applied.steers()
        stop = DriveCommand.stop(tuple(float(s) for s in held))
        if self.is_active:
            self._write(stop)
        self._last_applied = stop

    def read(self) -> DriveState:
        self._require_configured("read")
        state = self._read()
        return state

    @abc.abstractmethod
    def _write(self, applied: DriveCommand) -> None:
        """Send the (already clipped, finite) command to the hardware."""

    @abc.abstractmethod
    def _read(self) -> DriveState:
        """Return the latest measured state."""
