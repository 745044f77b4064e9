"""Ground-truth relations of the Freiburg SLAM benchmark (Kümmerle et al. 2009).

One relation per line, ``t1 t2 x y z roll pitch yaw``: the pose of the scan stamped ``t2`` in the frame
of the scan stamped ``t1``. Only the planar part (x, y, yaw) is kept; z, roll and pitch are read (so a
malformed line is still caught) and ignored. ``#`` lines and blank lines are skipped.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..se2 import wrap_angle
from ._text import open_text, parse_floats


@dataclass(frozen=True)
class Relations:
    t1: np.ndarray   # (K,) stamps of the reference scans
    t2: np.ndarray   # (K,) stamps of the related scans
    rel: np.ndarray  # (K, 3) pose of scan t2 in the frame of scan t1: (x, y, θ)

    def __len__(self) -> int:
        return len(self.t1)


def read_relations(path) -> Relations:
    rows = []
    with open_text(path) as fh:
        for lineno, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            vals = parse_floats(path, lineno, s.split(), 8, "relation (t1 t2 x y z roll pitch yaw)", finite=False)
            if not all(np.isfinite(vals)):
                raise InputError(path, "non-finite value in relation", lineno)
            rows.append((vals[0], vals[1], vals[2], vals[3], vals[7]))
    if not rows:
        raise InputError(path, "no relations in file")
    a = np.array(rows, dtype=float)
    rel = np.column_stack([a[:, 2], a[:, 3], wrap_angle(a[:, 4])])
    return Relations(t1=a[:, 0].copy(), t2=a[:, 1].copy(), rel=rel)
