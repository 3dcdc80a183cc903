"""Errors raised by the monohazard core.

Every user-facing error names what was wrong (file, field, frame) and why, so that
callers never need to branch on message text: branch on the class instead.
"""

from __future__ import annotations

from pathlib import Path


class MonohazardError(Exception):
    """Base class of every error monohazard raises on purpose."""


class ConfigError(MonohazardError):
    """A configuration file or value is invalid.

    Parameters
    ----------
    source : str or Path
        The file (or other source) the configuration came from.
    message : str
        What is wrong, including the field path and what was expected.
    """

    def __init__(self, source: str | Path, message: str) -> None:
        self.source = str(source)
        self.detail = message
        super().__init__(f"{self.source}: {message}")


class InputError(MonohazardError):
    """An input sequence (images, timestamps, poses) is missing or malformed."""

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        self.detail = message
        super().__init__(f"{self.path}: {message}")


class OutputError(MonohazardError):
    """The output folder cannot be used (not a folder, not writable, holds an earlier run)."""

    def __init__(self, path: str | Path, message: str) -> None:
        self.path = str(path)
        self.detail = message
        super().__init__(f"{self.path}: {message}")


class GeometryError(MonohazardError, ValueError):
    """An array or transform does not have the expected shape or properties."""
