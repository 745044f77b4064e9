"""KITTI odometry trajectories: one pose per line, the 3×4 matrix [R | t] row by row (12 numbers).

Planar poses become rotations about z with z = 0. KITTI files carry no stamps; ``write_kitti`` can write
them to a companion ``times.txt``-style file (one stamp per line).
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from ._text import data_lines, parse_floats
from .tum import _MAX_TILT, _check_trajectory


def kitti_row(x: float, y: float, theta: float) -> list[float]:
    c, s = math.cos(theta), math.sin(theta)
    return [c, -s, 0.0, x, s, c, 0.0, y, 0.0, 0.0, 1.0, 0.0]


def write_kitti(path: str | os.PathLike, poses, stamps=None, stamps_path: str | os.PathLike | None = None) -> None:
    """Write poses (N, 3) atomically; with ``stamps_path``, the stamps (N,) go there, one per line."""
    poses = np.asarray(poses, dtype=float)
    stamps_arr = np.zeros(len(poses)) if stamps is None else stamps
    _, poses = _check_trajectory(stamps_arr, poses)
    with atomic_write(path, "w", encoding="utf-8") as fh:
        for x, y, th in poses.tolist():
            fh.write(" ".join(repr(v) for v in kitti_row(x, y, th)) + "\n")
    if stamps_path is not None:
        if stamps is None:
            raise ValueError("write_kitti: stamps_path given without stamps")
        with atomic_write(stamps_path, "w", encoding="utf-8") as fh:
            for t in np.asarray(stamps, dtype=float).tolist():
                fh.write(f"{t!r}\n")


def read_kitti(path: str | os.PathLike) -> np.ndarray:
    """Read a KITTI file → poses (N, 3). Non-planar rows (tilted rotation or z ≠ 0) are rejected."""
    out = []
    for lineno, fields in data_lines(path):
        m = np.array(parse_floats(path, lineno, fields, 12, "KITTI pose (3x4 matrix)")).reshape(3, 4)
        if abs(m[2, 2] - 1.0) > _MAX_TILT or abs(m[2, 3]) > 1e-6:
            raise InputError(path, "pose is not planar (rotation not about z, or z != 0)", line=lineno)
        out.append((m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])))
    if not out:
        raise InputError(path, "no poses in file (empty KITTI trajectory)")
    return np.asarray(out, dtype=float)
