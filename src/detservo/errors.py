"""User-facing errors.

Every problem caused by input (a file, a record, a config key) raises
:class:`DetservoError` with a one-line message that names where the problem is
and what it is. The CLI prints that line and exits non-zero; it never shows a
traceback unless ``--debug`` is given.
"""

from __future__ import annotations

from os import PathLike


class DetservoError(Exception):
    """An error a user can act on: one line, naming the file/record and the problem."""

    def __init__(self, message: str, *, where: str | PathLike | None = None):
        self.where = None if where is None else str(where)
        self.problem = message
        super().__init__(f"{self.where}: {message}" if self.where else message)


class ConfigError(DetservoError):
    """A configuration file or dict is malformed (unknown key, wrong type, bad value)."""
