"""Line-oriented text input shared by the text readers (CARMEN, TUM, KITTI, CSV).

Files ending in ``.gz`` (or starting with the gzip magic) are decompressed on the fly, line by line, so
a large log is never loaded whole. Every failure a user can cause (missing file, folder instead of a
file, truncated or corrupt gzip, binary garbage) becomes an :class:`InputError` naming the file and
the line reached.
"""
from __future__ import annotations

import contextlib
import gzip
import io
import math
import os
import zlib
from pathlib import Path
from typing import Iterator

from ..errors import InputError

GZIP_MAGIC = b"\x1f\x8b"


def check_readable(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file")
    if p.is_dir():
        raise InputError(p, "is a folder, expected a file")
    return p


def is_gzip(path: str | os.PathLike) -> bool:
    with open(path, "rb") as fh:
        return fh.read(2) == GZIP_MAGIC


class _Lines:
    """Iterator over the text lines of a (possibly gzipped) file, translating decode errors."""

    def __init__(self, path: Path):
        self.path = path
        raw = gzip.open(path, "rb") if is_gzip(path) else open(path, "rb")
        self._raw = raw
        self._text = io.TextIOWrapper(raw, encoding="utf-8", errors="strict", newline=None)
        self.lineno = 0

    def __iter__(self):
        return self

    def __next__(self) -> str:
        try:
            line = next(self._text)
        except StopIteration:
            raise
        except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
            raise InputError(self.path, f"corrupt or truncated gzip data after line {self.lineno} ({exc})",
                             line=self.lineno + 1) from None
        except UnicodeDecodeError:
            raise InputError(self.path, "not a text file (undecodable bytes)", line=self.lineno + 1) from None
        self.lineno += 1
        return line

    def close(self):
        self._text.close()


@contextlib.contextmanager
def open_text(path: str | os.PathLike) -> Iterator[_Lines]:
    lines = _Lines(check_readable(path))
    try:
        yield lines
    finally:
        lines.close()


def data_lines(path: str | os.PathLike) -> Iterator[tuple[int, list[str]]]:
    """(line number, whitespace-split fields) of every line that is neither blank nor a ``#`` comment."""
    with open_text(path) as lines:
        for line in lines:
            s = line.strip()
            if s and not s.startswith("#"):
                yield lines.lineno, s.split()


def parse_floats(path, lineno: int, tokens, count: int | None, what: str, exact: bool = True,
                 finite: bool = True) -> list[float]:
    """``tokens`` → floats; ``count`` fields required (exactly, or at least if not ``exact``).

    With ``finite`` (the default) ``nan`` and ``inf`` are errors too: Python's float() accepts them, but
    no stamp, pose or measurement of these formats can be one, and past the reader they surface as
    failures far from the line that caused them."""
    if count is not None and (len(tokens) < count or (exact and len(tokens) != count)):
        raise InputError(path, f"expected {count} fields for {what}, found {len(tokens)}", line=lineno)
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        bad = next(i for i, t in enumerate(tokens) if not _is_float(t))
        raise InputError(path, f"field {bad + 1} ({tokens[bad]!r}) of {what} is not a number",
                         line=lineno) from None
    if finite:
        check_finite(path, lineno, values, what, tokens)
    return values


def check_finite(path, lineno: int, values, what: str, tokens=None) -> None:
    """Raise :class:`InputError` naming the first NaN or infinite value of ``values`` (a line's fields)."""
    for i, v in enumerate(values):
        if not math.isfinite(v):
            shown = tokens[i] if tokens is not None else v
            raise InputError(path, f"field {i + 1} ({shown!r}) of {what} is not a finite number", line=lineno)


def _is_float(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False
