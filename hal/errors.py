"""Errors of the hardware abstraction layer.

Every message says what went wrong and what to do about it.
"""

from __future__ import annotations


class HalError(Exception):
    """Base class of every error raised by a HAL device or backend."""


class DeviceNotConnectedError(HalError):
    """The device was used before ``configure()`` or after ``close()``."""


class DeviceNotActiveError(HalError):
    """A motion command was sent to a drive that is not activated."""


class DeviceTimeoutError(HalError):
    """The device did not answer in time."""


class DriveFaultError(HalError):
    """The drive reported a fault; the motors have been stopped."""


class InvalidCommandError(HalError, ValueError):
    """A command could not be applied (e.g. it holds NaN); the drive was stopped."""


class BackendNotFoundError(HalError, ValueError):
    """No backend of that name is registered."""


class MissingExtraError(HalError, ImportError):
    """A backend needs an optional dependency that is not installed."""


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message names the key."""
