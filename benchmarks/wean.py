"""Reader for the CMU Wean Hall logs (``robotdata*.log.gz``) and their occupancy map (``wean.dat.gz``).

Log lines (centimetres and radians):

    O x y θ t                                   odometry of the base
    L x y θ xl yl θl r1 … r180 t                odometry of the base and of the laser, 180 ranges over 180°

Ranges are in cm, beam i at bearing −90° + i·1° in the laser frame. The laser sits 25 cm ahead of the base
(``xl yl θl`` is that pose in the odometry frame), so scans are returned with base odometry and
``laser_offset`` (0.25 m, 0, 0).

``wean.dat``: a header of ``key value`` lines, then ``global_map[0]: W H`` and W·H numbers, one map row per
line, each the probability that the cell is *free* (−1: unknown), 10 cm cells. Occupied = known and
P(free) < 0.35.
"""
from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np

RANGE_MAX = 81.0  # SICK LMS: readings at its 81.9 m maximum mean no return
LASER_AHEAD = 0.25


def read_wean_log(path) -> list:
    """The laser lines of a Wean log as :class:`rsm_graph.io.scan.Scan` (base odometry, laser offset)."""
    from rsm_graph.errors import InputError
    from rsm_graph.io.scan import make_scan

    path = Path(path)
    scans = []
    with gzip.open(path, "rt") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.startswith("L "):
                continue
            parts = line.split()
            if len(parts) != 1 + 6 + 180 + 1:
                raise InputError(path, f"L line has {len(parts) - 1} fields, expected 187", line=lineno)
            try:
                v = np.array(parts[1:], dtype=float)
            except ValueError:
                raise InputError(path, "L line has a non-numeric field", line=lineno) from None
            x, y, th = v[0] / 100, v[1] / 100, v[2]
            ranges = v[6:186] / 100
            scans.append(make_scan(v[186], ranges, -np.pi / 2, np.pi / 180, 0.0, RANGE_MAX, odom=(x, y, th),
                                   laser_offset=(LASER_AHEAD, 0.0, 0.0), index=lineno))
    return scans


def read_wean_map(path) -> tuple[np.ndarray, float]:
    """(occupied (H, W) bool with row 0 at y = 0, resolution in m) from ``wean.dat.gz``."""
    with gzip.open(path, "rt") as fh:
        text = fh.read()
    head, body = text.split("global_map[0]:", 1)
    res_cm = 10.0
    for line in head.splitlines():
        if line.strip().endswith(tuple("0123456789")) and "resolution" in line:
            res_cm = float(line.split()[-1])
    dims, values = body.split("\n", 1)
    w, h = (int(s) for s in dims.split())
    grid = np.array(values.split(), dtype=float).reshape(w, h)
    occ = (grid >= 0) & (grid < 0.35)
    return occ, res_cm / 100.0
