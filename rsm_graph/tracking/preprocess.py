"""Scan preprocessing: range limits and voxel downsampling of the valid returns (laser frame)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PreprocessConfig:
    min_range: float = field(default=0.0, metadata=dict(
        min=0.0, help="metres: returns at or below this are dropped (in addition to the sensor's range_min)"))
    max_range: float | None = field(default=None, metadata=dict(
        min=0.0, help="metres: returns at or beyond this are dropped (null: the sensor's range_max)"))
    voxel: float = field(default=0.05, metadata=dict(
        min=0.0, help="metres: keep one point (the centroid) per voxel of this size; 0 keeps every return"))
    min_points: int = field(default=20, metadata=dict(
        min=3, help="a scan with fewer usable points is not matched (its pose comes from odometry)"))


def scan_points(scan, config: PreprocessConfig, velocity=None, duration: float = 0.0) -> np.ndarray:
    """(k, 2) laser-frame points of the scan's valid returns inside the configured range limits.

    With a ``velocity`` (vx, vy, ω of the laser in its own frame, per second) and the sweep ``duration``
    (seconds from the first to the last beam), the points are de-skewed to the mid-sweep pose.
    """
    keep = np.asarray(scan.valid, dtype=bool) & (scan.ranges > config.min_range)
    if config.max_range is not None:
        keep &= scan.ranges < config.max_range
    r = scan.ranges[keep]
    a = scan.angles[keep]
    pts = np.column_stack((r * np.cos(a), r * np.sin(a)))
    if velocity is None or duration == 0.0 or len(a) == 0 or scan.angles[-1] == scan.angles[0]:
        return pts
    first, last = scan.angles[0], scan.angles[-1]
    return deskew(pts, duration * ((a - first) / (last - first) - 0.5), velocity)


def deskew(points: np.ndarray, times: np.ndarray, velocity) -> np.ndarray:
    """Points measured at ``times`` (seconds from the reference instant) while the laser moved with the
    constant ``velocity`` (vx, vy, ω in the laser frame), expressed in the laser frame at the reference.

    A rotating-mirror scanner takes its beams one after another: while the robot turns at ω, the beam
    at time t sees the world from a frame turned by ωt. Matching two such scans taken at different
    turn rates biases the estimated rotation by about ω·duration / field of view of each turn, which
    accumulates into heading drift. The pose at t is Exp(ξt); for the milliseconds of a sweep the translation is
    v·t to first order.
    """
    vx, vy, w = (float(v) for v in velocity)
    th = w * times
    c, s = np.cos(th), np.sin(th)
    x, y = points[:, 0], points[:, 1]
    return np.column_stack((c * x - s * y + vx * times, s * x + c * y + vy * times))


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """Centroid of the points in each occupied voxel; deterministic (voxels in sorted key order)."""
    if voxel <= 0 or len(points) == 0:
        return points
    cells = np.floor(points / voxel).astype(np.int64)
    # one integer key per cell whose order is the lexicographic (x, y) order: a 1-D unique is several
    # times faster than np.unique(axis=0), which sorts a structured view
    cells -= cells.min(axis=0)
    key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.column_stack((np.bincount(inverse, points[:, 0], len(counts)),
                            np.bincount(inverse, points[:, 1], len(counts))))
    return sums / counts[:, None]
