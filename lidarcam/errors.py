"""The one error hierarchy of lidarcam.

Library code raises these; the CLI turns them into a one-line message and exit code 2.
Messages name the file (when there is one) and what was expected.
"""

from __future__ import annotations


class LidarcamError(Exception):
    """Base of every error lidarcam raises on purpose."""


class DataError(LidarcamError):
    """Unreadable or inconsistent input data (a file, an array, a frame)."""


class ConfigError(LidarcamError):
    """Bad settings: a missing or contradictory option, an invalid YAML setting."""


class CalibrationError(LidarcamError):
    """Calibration cannot be done: too few usable captures, no convergence."""
