"""Hardware abstraction layer: interfaces, typed data, errors, and a registry of backends.

Backends (CAN, pybullet, OpenCV, MCAP replay, fakes) are imported lazily through
:mod:`hal.registry`; importing ``hal`` pulls in nothing heavy.
"""

from hal.errors import (
    BackendNotFoundError,
    ConfigError,
    DeviceNotActiveError,
    DeviceNotConnectedError,
    DeviceTimeoutError,
    DriveFaultError,
    HalError,
    InvalidCommandError,
    MissingExtraError,
)
from hal.interfaces import Camera, Drive
from hal.registry import backend_names, create, load_backend
from hal.types import (
    MODULE_NAMES,
    DriveCommand,
    DriveLimits,
    DriveState,
    Frame,
    WheelCommand,
    WheelState,
)

__all__ = [
    "MODULE_NAMES",
    "BackendNotFoundError",
    "Camera",
    "ConfigError",
    "DeviceNotActiveError",
    "DeviceNotConnectedError",
    "DeviceTimeoutError",
    "Drive",
    "DriveCommand",
    "DriveFaultError",
    "DriveLimits",
    "DriveState",
    "Frame",
    "HalError",
    "InvalidCommandError",
    "MissingExtraError",
    "WheelCommand",
    "WheelState",
    "backend_names",
    "create",
    "load_backend",
]
