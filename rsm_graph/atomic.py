"""Atomic outputs: a file or a whole output folder appears complete or not at all.

Files are written to a temporary sibling and renamed into place (rename is atomic on POSIX within one
file system). A run's output folder is assembled in a temporary sibling folder and swapped in at the end,
so an error or Ctrl-C leaves the previous contents (or nothing) but never a half-written result.
"""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path
from typing import IO, Iterator


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: Path, directory: bool) -> None:
    # mkstemp/mkdtemp create 0600/0700 entries; give the final output the permissions an ordinary
    # open()/mkdir() would have had, so maps and trajectories are readable by other users and tools.
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs) -> Iterator[IO]:
    """Open a temporary file next to ``path``; on clean exit fsync it and rename it onto ``path``."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, expected a file name", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with open(tmp, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        _publish_mode(Path(tmp), directory=False)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(text)


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_write(path, "wb") as fh:
        fh.write(data)


# Written into every output folder: only folders carrying it (or empty ones) are ever replaced, so a
# mistyped `--out .` or `--out data` cannot delete the user's files, inputs included.
OUTPUT_MARKER = ".rsm-graph-output"


def check_replaceable(path: str | os.PathLike) -> None:
    """Raise OSError unless ``path`` is absent, an empty folder or an earlier output folder. Commands call
    it before their work, so that a bad ``--out`` fails at once rather than after a long run."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "exists and is not a folder", str(path))
    if path.is_dir() and any(path.iterdir()) and not (path / OUTPUT_MARKER).exists():
        raise FileExistsError(errno.EEXIST, "folder exists, is not empty and is not an earlier rsm-graph "
                              "output; not replacing it (choose a new or empty --out)", str(path))


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder to fill; on clean exit it replaces ``path`` (whose old contents go).

    ``path`` must not exist, be empty, or be an earlier output folder (it holds :data:`OUTPUT_MARKER`);
    anything else is refused before any work is done. On any exception, including KeyboardInterrupt, the
    temporary folder is removed and ``path`` is left exactly as it was.
    """
    path = Path(path).absolute()
    check_replaceable(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        (tmp / OUTPUT_MARKER).write_text("written by rsm-graph; this folder is replaced by the next run\n")
        _publish_mode(tmp, directory=True)
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
