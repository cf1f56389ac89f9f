"""The HAL interfaces, as ``typing.Protocol``\\ s.

Lifecycle, in the spirit of ros2_control::

    configure()  -> communication up, no motion        (state: "configured")
    activate()   -> motion enabled                      (state: "active")
    read()/write() every cycle
    deactivate() -> motors stopped, motion disabled     (state: "configured")
    close()      -> communication down                  (state: "closed")

Every transition is idempotent, and a device is a context manager: ``with dev:`` configures
it and ``__exit__`` deactivates and closes it, also after an exception.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from hal.types import DriveCommand, DriveLimits, DriveState, Frame


@runtime_checkable
class Lifecycle(Protocol):
    @property
    def state(self) -> str:
        """One of ``"unconfigured"``, ``"configured"``, ``"active"``, ``"closed"``."""
        ...

    def configure(self) -> None: ...

    def activate(self) -> None: ...

    def deactivate(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Lifecycle: ...

    def __exit__(self, *exc: object) -> None: ...


@runtime_checkable
class Drive(Lifecycle, Protocol):
    """A 4-wheel-steering drive: four modules, each with a drive motor and a steering motor."""

    limits: DriveLimits

    def write(self, command: DriveCommand) -> DriveCommand:
        """Send one set-point per module; returns the command actually applied after limits.

        Raises:
            InvalidCommandError: the command holds NaN/inf; the drive has been stopped.
            DeviceNotActiveError: the drive is not active (no motion before ``activate()``).
        """
        ...

    def read(self) -> DriveState:
        """The latest measured state of every module (never blocks for long)."""
        ...

    def stop(self) -> None:
        """Zero speed on every module now; the drive stays active. Safe in any state."""
        ...


@runtime_checkable
class Camera(Lifecycle, Protocol):
    """A camera that delivers RGB frames."""

    def read(self) -> Frame:
        """The newest frame (blocks at most about one frame period)."""
        ...
