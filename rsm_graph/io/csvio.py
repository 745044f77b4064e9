"""CSV trajectories: a header row ``stamp,x,y,theta`` (plus any extra named columns), one pose per row."""
from __future__ import annotations

import csv
import os

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from ._text import open_text, parse_floats
from .tum import _check_trajectory

COLUMNS = ("stamp", "x", "y", "theta")


def write_csv(path: str | os.PathLike, stamps, poses, extra: dict | None = None) -> None:
    """Write stamps (N,) and poses (N, 3) atomically; ``extra`` maps column name → (N,) values."""
    stamps, poses = _check_trajectory(stamps, poses)
    extra = {k: np.asarray(v).reshape(-1) for k, v in (extra or {}).items()}
    for k, v in extra.items():
        if v.shape[0] != stamps.shape[0]:
            raise ValueError(f"write_csv: column {k!r} has {v.shape[0]} values for {stamps.shape[0]} poses")
    with atomic_write(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(COLUMNS) + list(extra))
        cols = [stamps, poses[:, 0], poses[:, 1], poses[:, 2]] + list(extra.values())
        for row in zip(*[c.tolist() for c in cols]):
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])


def read_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV written by :func:`write_csv` (columns found by name) → (stamps (N,), poses (N, 3))."""
    with open_text(path) as fh:
        rows = csv.reader(fh)
        try:
            header = [h.strip() for h in next(rows)]
        except StopIteration:
            raise InputError(path, "empty file") from None
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise InputError(path, f"header lacks column(s) {', '.join(missing)} (found: {', '.join(header)})",
                             line=1)
        idx = [header.index(c) for c in COLUMNS]
        stamps, poses = [], []
        for lineno, row in enumerate(rows, 2):
            if not row:
                continue
            if len(row) != len(header):
                raise InputError(path, f"expected {len(header)} fields, found {len(row)}", line=lineno)
            t, x, y, th = parse_floats(path, lineno, [row[i] for i in idx], 4, "CSV pose")
            stamps.append(t)
            poses.append((x, y, th))
    if not stamps:
        raise InputError(path, "no poses in file")
    return np.asarray(stamps), np.asarray(poses).reshape(-1, 3)
