"""Errors of the logs package. Every message says what is wrong and what to do."""

from __future__ import annotations


class LogError(Exception):
    """Base class of every error raised by :mod:`logs`."""


class LogFormatError(LogError, ValueError):
    """The file is not an MCAP file, or its structure is damaged."""


class LogTruncatedError(LogFormatError):
    """The file ends early (its writer was killed); ``soccerbot logs recover`` can fix it."""


class LogDecodeError(LogError, ValueError):
    """A message's payload does not decode according to its channel's schema."""


class LogWriteError(LogError, OSError):
    """The recorder could not write (disk full, file-size limit, permissions); it stopped."""


class UnknownTopicError(LogError, ValueError):
    """A topic that :mod:`logs.channels` does not list."""
