"""User-facing errors: one line, naming the file or field and what was expected."""

from __future__ import annotations


class DimeError(Exception):
    """An error caused by the user's input or environment.

    The CLI prints ``str(error)`` on one line and exits with a non-zero code, without a traceback.
    Raise it with a message that names the file or field and says what was expected.
    """

    exit_code: int = 2


class ConfigError(DimeError):
    """A configuration or data file (hand description, calibration profile, episode) is invalid."""


class SafetyError(DimeError):
    """A safety check stopped the hand (watchdog, lost feedback, limits)."""

    exit_code = 3
