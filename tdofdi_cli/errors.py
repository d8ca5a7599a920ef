"""The exception tree and the exit codes.

Every error a user can cause is a :class:`TdofdiError`; the CLI turns it into one line on
stderr and :attr:`ExitStatus.ERROR`. Lower-level errors are wrapped with context
(``raise BadLog(...) from err``).
"""

from __future__ import annotations

from enum import IntEnum


class ExitStatus(IntEnum):
    """Exit codes. ``detect`` follows grep: 0 healthy, 1 fault found, 2 error."""

    OK = 0
    FAULT = 1
    ERROR = 2


class TdofdiError(Exception):
    """Base of every error tdofdi reports to the user."""


class BadOptions(TdofdiError):
    """Options that contradict each other or are out of range."""


class BadModel(TdofdiError):
    """A URDF that cannot be read, unknown joints, unsupported joint types."""


class BadLog(TdofdiError):
    """A log that cannot be read or does not carry what the observer needs."""


class ThresholdsMismatch(TdofdiError):
    """Thresholds whose configuration does not match the options or the log."""


class BadSettings(TdofdiError):
    """A settings file with an unknown key or a wrong type."""
