"""The project's errors: what bad input ends in, one line that names the file and the problem.

The CLI prints a `QantaraError` as one line on stderr and exits with status 2; any other
exception is a bug and keeps its traceback. Each kind also derives from the built-in
exception a caller would expect (ValueError, RuntimeError), so `except ValueError` works.
"""

from __future__ import annotations


class QantaraError(Exception):
    """Base of every error the project raises on purpose."""


class ConfigError(QantaraError, ValueError):
    """A config value, override, preset, command-line option or env option that is not valid."""


class DatasetError(QantaraError, ValueError):
    """A dataset file (or its stats JSON) that cannot be used, with the file, column, row."""


class CheckpointError(QantaraError, ValueError):
    """A checkpoint folder whose weights or config cannot be used."""


class ResumeConfigMismatch(ConfigError):
    """--resume with a config that is not the checkpoint's."""


class TrainingDiverged(QantaraError, RuntimeError):
    """A non-finite loss or gradient: training stops before the update, checkpoints kept."""
