"""Atomic outputs: a file or a whole output folder appears complete or not at all, and nothing that
rsm-graph did not write is ever deleted.

Files are written to a temporary sibling and renamed into place (rename is atomic on POSIX within one
file system). An output folder is assembled in a temporary sibling folder and swapped in at the end, so
an error or Ctrl-C leaves the previous contents (or nothing) but never a half-written result.

Every output folder holds :data:`OUTPUT_MARKER`, a small JSON file naming the command that wrote it and
the entries it wrote. A folder is replaced only when it is absent, empty, or such an output folder of the
*same* command holding nothing but what that command wrote; anything else (a folder of inputs, files a
user added, the outputs of another command, an input of this command inside it) is refused with one line
by :func:`check_replaceable`, which the commands call before their work starts.

Temporary entries are named ``.NAME.rsm-PID-XXXX.tmp`` (and ``.old`` for the previous folder during the
swap); temporary folders carry :data:`TEMP_MARKER`. A run killed with SIGKILL cannot remove them, so the
next write to the same path removes those whose process is gone (and puts back a previous folder a kill
left half-swapped). Entries of other tools, or without the marker, are never touched.
"""
from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import IO, Iterable, Iterator

from .errors import OutputError

# Written into every output folder: only folders carrying it are ever replaced, so a mistyped
# `--out .` or `--out data` cannot delete the user's files, inputs included.
OUTPUT_MARKER = ".rsm-graph-output"
# Written into every temporary folder while it is being filled (holds the writer's process id).
TEMP_MARKER = ".rsm-graph-temp"
_TOOL = "rsm-graph"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _publish_mode(path: Path, directory: bool) -> None:
    # mkstemp/mkdtemp create 0600/0700 entries; give the final output the permissions an ordinary
    # open()/mkdir() would have had, so maps and trajectories are readable by other users and tools.
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def _temp_prefix(path: Path) -> str:
    return f".{path.name}.rsm-{os.getpid()}-"


def _stale_pattern(path: Path) -> re.Pattern:
    return re.compile(rf"^\.{re.escape(path.name)}\.rsm-(\d+)-[A-Za-z0-9_]+\.(tmp|old)$")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, but belongs to someone else
        return True
    return True


def clean_stale(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary entries that killed writers of ``path`` left beside it → what was removed.

    Only entries named like ours, whose process no longer runs, are touched: temporary files, temporary
    folders holding :data:`TEMP_MARKER`, and previous output folders (holding :data:`OUTPUT_MARKER`) that a
    kill during the final swap left aside — put back if ``path`` is missing, else removed (only the
    entries their marker lists)."""
    path = Path(path).absolute()
    parent = path.parent
    if not parent.is_dir():
        return []
    pattern = _stale_pattern(path)
    removed = []
    try:
        entries = sorted(parent.iterdir())
    except OSError:
        return []
    for entry in entries:
        m = pattern.match(entry.name)
        if not m or _alive(int(m.group(1))):
            continue
        kind = m.group(2)
        with contextlib.suppress(OSError):
            if kind == "tmp" and entry.is_file() and not entry.is_symlink():
                entry.unlink()
                removed.append(entry)
            elif kind == "tmp" and entry.is_dir() and (entry / TEMP_MARKER).is_file():
                shutil.rmtree(entry)
                removed.append(entry)
            elif kind == "old" and entry.is_dir() and (entry / OUTPUT_MARKER).is_file():
                if not path.exists():
                    os.replace(entry, path)
                else:
                    _remove_output(entry)
                removed.append(entry)
    return removed


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs) -> Iterator[IO]:
    """Open a temporary file next to ``path``; on clean exit fsync it and rename it onto ``path``."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, expected a file name", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(path)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=".tmp", dir=path.parent)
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


def json_safe(obj):
    """``obj`` with NumPy scalars/arrays as plain Python values and NaN/±inf as None (JSON has no
    non-finite numbers; ``json.dumps`` would write the invalid tokens ``NaN``/``Infinity``)."""
    if isinstance(obj, dict):
        return {str(k) if not isinstance(k, str) else k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):  # NumPy array or scalar
        return json_safe(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def json_text(obj, indent: int | None = 2) -> str:
    """Valid JSON for ``obj`` (see :func:`json_safe`), with a final newline."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, obj, indent: int | None = 2) -> None:
    write_text(path, json_text(obj, indent))


# ---------------------------------------------------------------------------------------- folders

def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of an output folder: ``{"command": ..., "files": [...]}``; ``{}`` for a marker of an
    older version (which does not list its files); None if ``folder`` holds none."""
    p = Path(folder) / OUTPUT_MARKER
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("written_by") != _TOOL or not isinstance(data.get("files"), list):
        return {}
    return data


def _foreign(folder: Path, marker: dict) -> list[str]:
    """Entries of an output folder that its marker does not list (someone else put them there)."""
    listed = set(marker.get("files", ()))
    return sorted(e.name for e in folder.iterdir() if e.name != OUTPUT_MARKER and e.name not in listed)


def _is_within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def check_output_location(path: str | os.PathLike) -> None:
    """Raise :class:`OutputError` unless a file or folder can be created at ``path``: the nearest existing
    ancestor must be a folder we may write into (``--out notes.txt/x`` fails now, not after the run)."""
    path = Path(path).absolute()
    anc = path.parent
    while not anc.exists():
        if anc.is_symlink():  # a dangling link: mkdir would fail
            raise OutputError(path, f"cannot be created: {anc} is a broken link")
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(path, f"cannot be created: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(path, f"cannot be created: no permission to write into {anc}")


def check_replaceable(path: str | os.PathLike, command: str | None = None,
                      inputs: Iterable[str | os.PathLike | None] = ()) -> None:
    """Raise :class:`OutputError` unless ``path`` may become the output folder of ``command``.

    Allowed: a path that does not exist yet, an empty folder, or an earlier output folder of the same
    command that holds only what it wrote. Refused: files, folders holding anything rsm-graph did not
    write, folders written by another command, and any folder an input lies in (or lies in an input).
    Also removes what killed earlier writers of ``path`` left beside it (:func:`clean_stale`).
    """
    path = Path(path).absolute()
    check_output_location(path)
    clean_stale(path)
    real = Path(os.path.realpath(path))
    for inp in inputs:
        if inp is None or not os.path.exists(inp):
            continue
        ri = Path(os.path.realpath(inp))
        if ri == real:
            raise OutputError(path, "is an input of this command; choose another output path")
        if _is_within(ri, real):
            raise OutputError(path, f"holds the input {inp}, which replacing the folder would delete; "
                                    "choose another --out")
        if _is_within(real, ri):
            raise OutputError(path, f"lies inside the input {inp}; choose an --out outside it")
    if not path.exists() and not path.is_symlink():
        return
    if not path.is_dir():
        raise OutputError(path, "exists and is not a folder; not replacing it (choose a new or empty --out)")
    if _own_temp(path):
        return
    if not any(path.iterdir()):
        return
    marker = read_marker(path)
    if marker is None:
        raise OutputError(path, "folder exists, is not empty and is not an earlier rsm-graph output; not "
                                "replacing it (choose a new or empty --out)")
    if not marker:
        raise OutputError(path, "is an output folder of an older rsm-graph, whose marker does not list the "
                                "files it wrote; not replacing it (delete it yourself or choose another --out)")
    other = marker.get("command")
    if command is not None and other != command:
        raise OutputError(path, f"holds the outputs of `rsm-graph {other}`, which this `{command}` would "
                                "delete; choose another --out")
    foreign = _foreign(path, marker)
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        raise OutputError(path, f"holds {foreign[0]!r}{more}, which rsm-graph did not write there; not "
                                "replacing the folder (move them away or choose another --out)")


def _own_temp(path: Path) -> bool:
    """True if ``path`` is a temporary folder this process is filling (an output nested in another)."""
    try:
        return int((path / TEMP_MARKER).read_text().strip()) == os.getpid()
    except (OSError, ValueError):
        return False


def _remove_output(folder: Path) -> None:
    """Delete what an output folder's marker lists, then the marker and the folder if it is empty."""
    marker = read_marker(folder) or {}
    for name in marker.get("files", ()):
        if "/" in name or name in ("", ".", ".."):
            continue
        p = folder / name
        with contextlib.suppress(FileNotFoundError):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    with contextlib.suppress(FileNotFoundError):
        (folder / OUTPUT_MARKER).unlink()
    with contextlib.suppress(OSError):
        folder.rmdir()


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, command: str = "output",
                     inputs: Iterable[str | os.PathLike | None] = ()) -> Iterator[Path]:
    """Yield a temporary folder to fill; on clean exit it replaces ``path`` as the output of ``command``.

    ``path`` must be acceptable to :func:`check_replaceable` (checked again here). On any exception,
    including KeyboardInterrupt, the temporary folder is removed and ``path`` is left exactly as it was.
    Files that appear in ``path`` while the temporary folder is filled are kept (moved into the new
    folder); if one has the name of a new output, nothing is replaced and an :class:`OutputError` says so.
    Inside a temporary folder of this process (an output written into another), ``path`` itself is
    yielded: the outer folder is swapped in as a whole.
    """
    path = Path(path).absolute()
    inputs = tuple(inputs)
    check_replaceable(path, command, inputs)
    if path.is_dir() and _own_temp(path):
        yield path
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=_temp_prefix(path), suffix=".tmp", dir=path.parent))
    (tmp / TEMP_MARKER).write_text(f"{os.getpid()}\n")
    try:
        yield tmp
        (tmp / TEMP_MARKER).unlink()
        files = sorted(e.name for e in tmp.iterdir() if e.name != OUTPUT_MARKER)
        (tmp / OUTPUT_MARKER).write_text(json.dumps(
            {"written_by": _TOOL, "command": command, "files": files}, indent=1) + "\n")
        _publish_mode(tmp, directory=True)
        _swap(tmp, path, files)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap(tmp: Path, path: Path, files: list[str]) -> None:
    """Put the filled ``tmp`` in place of ``path``; on any failure on the way, leave ``path`` as it was."""
    old, moved = None, []
    try:
        if path.exists():
            marker = read_marker(path)
            keep = _foreign(path, marker) if marker else [e.name for e in path.iterdir()]
            clash = sorted(set(keep) & set(files))
            if clash:
                raise OutputError(path, f"{clash[0]!r} appeared in the folder while this run wrote its outputs; "
                                        "nothing was replaced (move it away and run again)")
            for name in keep:  # kept: added while we worked (they stay unlisted in the new marker)
                os.replace(path / name, tmp / name)
                moved.append(name)
            old = Path(tempfile.mkdtemp(prefix=_temp_prefix(path), suffix=".old", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
        os.replace(tmp, path)
    except BaseException:
        if old is not None and not path.exists():
            os.replace(old, path)  # the previous folder goes back
        for name in moved:
            with contextlib.suppress(OSError):
                os.replace(tmp / name, path / name)
        raise
    if old is not None:
        _remove_output(old)
        with contextlib.suppress(OSError):
            old.rmdir()  # an empty folder without a marker (the target was an empty folder)
