"""The expected failures of quadrl, each with the exit code the scripts report it with.

Library code raises these; :mod:`quadrl.cli` turns them into one line on stderr and
:attr:`QuadrlError.exit_code` (``docs/reliability.md`` lists the codes). Anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations


class QuadrlError(Exception):
    """Base of the expected failures; ``exit_code`` is the scripts' exit status."""

    exit_code = 1


class ConfigError(QuadrlError, ValueError):
    """A config value is missing, unknown, of the wrong type or out of range."""

    exit_code = 2


class RunDirError(QuadrlError):
    """A run dir is held by another run, or holds a run this command may not touch."""

    exit_code = 3


class CheckpointError(QuadrlError, ValueError):
    """A checkpoint is missing, truncated, unreadable or does not match the config."""

    exit_code = 4


class DataError(QuadrlError, ValueError):
    """A saved output (CSV scalars, trajectories, summary) is empty, truncated or garbled."""

    exit_code = 6


class DivergenceError(QuadrlError):
    """Training produced a non-finite loss, gradient or parameter."""

    exit_code = 7


IO_EXIT_CODE = 5
"""Exit status for an ``OSError`` (permission denied, disk full, missing output dir)."""


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """No checkpoint at the given path."""
