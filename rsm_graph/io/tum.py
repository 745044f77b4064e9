"""TUM trajectory files: one pose per line, ``t x y z qx qy qz qw`` (the format evo reads).

Planar poses are written with z = 0 and a pure-yaw quaternion. Stamps and coordinates use Python's
shortest round-trip float repr, so ``read_tum(write_tum(...))`` returns bit-identical values.
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from ._text import data_lines, parse_floats

HEADER = "# timestamp x y z qx qy qz qw"

# A 2D trajectory must not tilt: anything beyond this (radians of roll/pitch) is a 3D file we would
# silently flatten, so it is rejected rather than projected.
_MAX_TILT = 1e-3


def _check_trajectory(stamps, poses):
    stamps = np.asarray(stamps, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] != stamps.shape[0]:
        raise ValueError(f"write_tum: need stamps (N,) and poses (N, 3); got {stamps.shape} and {poses.shape}")
    if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(poses))):
        raise ValueError("write_tum: stamps and poses must be finite")
    return stamps, poses


def format_tum_line(t: float, x: float, y: float, theta: float) -> str:
    half = 0.5 * float(theta)
    return f"{float(t)!r} {float(x)!r} {float(y)!r} 0.0 0.0 0.0 {math.sin(half)!r} {math.cos(half)!r}"


def write_tum(path: str | os.PathLike, stamps, poses, header: bool = True) -> None:
    """Write a planar trajectory (poses (N, 3) of x, y, θ) atomically as a TUM file."""
    stamps, poses = _check_trajectory(stamps, poses)
    with atomic_write(path, "w", encoding="utf-8") as fh:
        if header:
            fh.write(HEADER + "\n")
        for t, (x, y, th) in zip(stamps.tolist(), poses.tolist()):
            fh.write(format_tum_line(t, x, y, th) + "\n")


def quaternion_to_yaw(qx, qy, qz, qw) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _tilt(qx, qy, qz, qw) -> float:
    """Angle between the rotated z axis and the world z axis."""
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    return math.acos(max(-1.0, min(1.0, zz)))


def read_tum(path: str | os.PathLike, require_increasing: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file → (stamps (N,), poses (N, 3) of x, y, yaw).

    Blank lines and ``#`` comments are skipped. A line without 8 numbers, a zero quaternion, a tilted
    (non-planar) pose or a stamp not after the previous one raises :class:`InputError` naming the line.
    """
    stamps, poses = [], []
    for lineno, fields in data_lines(path):
        t, x, y, _z, qx, qy, qz, qw = parse_floats(path, lineno, fields, 8, "TUM pose (t x y z qx qy qz qw)")
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not n > 1e-9:
            raise InputError(path, "quaternion has zero length", line=lineno)
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        if _tilt(qx, qy, qz, qw) > _MAX_TILT:
            raise InputError(path, "pose is not planar (roll/pitch non-zero); rsm_graph trajectories "
                                   "are 2D", line=lineno)
        if require_increasing and stamps and not t > stamps[-1]:
            raise InputError(path, f"stamp {t!r} is not after the previous one ({stamps[-1]!r})",
                             line=lineno)
        stamps.append(t)
        poses.append((x, y, quaternion_to_yaw(qx, qy, qz, qw)))
    if not stamps:
        raise InputError(path, "no poses in file (empty TUM trajectory)")
    return np.asarray(stamps, dtype=float), np.asarray(poses, dtype=float).reshape(-1, 3)
