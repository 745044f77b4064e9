"""User-facing errors.

Anything a user can cause (a bad file, a bad config value, a log too short to process) raises
:class:`RsmError`. The CLI prints its message as one line on stderr and exits non-zero; it never shows a
traceback for these. Library callers can catch it like any other exception.
"""
from __future__ import annotations


class RsmError(Exception):
    """An error caused by the input or the configuration; the message is shown to the user as is."""

    exit_code = 2


class InputError(RsmError, ValueError):
    """A malformed input file. The message names the file and, where known, the line or message index."""

    def __init__(self, path, message: str, line: int | None = None, what: str = "line"):
        self.path = str(path)
        self.line = line
        self.reason = message
        self.what = what
        where = f"{self.path}:{line}" if line is not None and what == "line" else (
            f"{self.path} ({what} {line})" if line is not None else self.path)
        super().__init__(f"{where}: {message}")

    def __reduce__(self):
        # pickled with its constructor's arguments: an error raised in a worker process (calibration,
        # demo) must reach the parent as itself, not break the pool on unpickling
        return type(self), (self.path, self.reason, self.line, self.what)


class ConfigError(RsmError, ValueError):
    """An invalid configuration: unknown key, wrong type or out-of-range value."""


class UsageError(RsmError, ValueError):
    """A request that cannot be carried out as given: a bad argument, or inputs too small for it."""


class OutputError(RsmError, OSError):
    """An output path that cannot be written without losing something (or at all); checked before any
    work, so that a bad ``--out`` fails at once. An OSError too, for callers that catch those."""

    def __init__(self, path, message: str):
        super().__init__(17, message, str(path))  # 17: EEXIST, the usual case

    def __str__(self) -> str:
        return f"{self.filename}: {self.strerror}"

    def __reduce__(self):
        return type(self), (self.filename, self.strerror)
