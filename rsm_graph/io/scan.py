"""One laser scan as every reader delivers it.

Conventions: poses are read-only NumPy arrays (x, y, θ), θ in (-π, π] (``se2.canonical``); ``angles``
are beam bearings in the laser frame (counter-clockwise, 0 = laser forward); ``odom`` is the odometry
pose of the robot *base* at ``stamp`` (world_T_base); ``laser_offset`` is base_T_laser, so the laser's
odometry pose is ``odom ∘ laser_offset`` (:meth:`Scan.laser_odom`). ``valid`` is False for NaN/inf
and for readings ≤ range_min or ≥ range_max: scanners report "no return" as their maximum range, so a
reading at range_max is not an obstacle.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .. import se2


def _pose(p) -> np.ndarray:
    out = se2.canonical(se2.from_pose2(p))
    out.flags.writeable = False
    return out


IDENTITY = _pose((0.0, 0.0, 0.0))


@dataclass(frozen=True, eq=False)
class Scan:
    stamp: float
    ranges: np.ndarray
    angles: np.ndarray
    valid: np.ndarray
    odom: np.ndarray | None
    laser_offset: np.ndarray = field(default_factory=lambda: IDENTITY)
    range_min: float = 0.0
    range_max: float = float("inf")
    #: remission / intensity per beam when the log has them, else None
    intensities: np.ndarray | None = None
    #: the laser's pose as stored in the log (CARMEN FLASER/ROBOTLASER ``x y θ``; in a SLAM-corrected
    #: log this is the corrected pose), world_T_laser; None for formats without one
    log_pose: np.ndarray | None = None
    #: where the scan came from: line number (text logs) or message index (bags)
    index: int = -1
    #: seconds from the first to the last beam when the log records it (ROS ``time_increment``), else 0
    duration: float = 0.0

    def points(self) -> np.ndarray:
        """(k, 2) laser-frame points of the valid beams."""
        r = self.ranges[self.valid]
        a = self.angles[self.valid]
        return np.column_stack((r * np.cos(a), r * np.sin(a)))

    def points_in_base(self) -> np.ndarray:
        """(k, 2) valid points in the robot base frame (laser_offset applied)."""
        return se2.transform_points(self.laser_offset, self.points())

    def laser_odom(self) -> np.ndarray | None:
        """The laser's odometry pose, world_T_laser = odom ∘ laser_offset (None without odometry)."""
        return None if self.odom is None else se2.compose(self.odom, self.laser_offset)

    @property
    def n_beams(self) -> int:
        return int(self.ranges.shape[0])

    def odom_xyt(self) -> np.ndarray | None:
        """A writable copy of ``odom``."""
        return None if self.odom is None else np.array(self.odom)


def valid_mask(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    # comparisons with NaN are False (and NumPy does not warn on them), so NaN and ±inf drop out here
    return (ranges > range_min) & (ranges < range_max)


@functools.lru_cache(maxsize=64)
def beam_angles(n: int, angle_min: float, increment: float) -> np.ndarray:
    """Bearings ``angle_min + i·increment``; cached and read-only because every scan of a log shares them."""
    a = angle_min + increment * np.arange(n, dtype=float)
    a.flags.writeable = False
    return a


def make_scan(stamp: float, ranges, angle_min: float, increment: float, range_min: float,
              range_max: float, odom=None, laser_offset=None, intensities=None, log_pose=None,
              index: int = -1, duration: float = 0.0) -> Scan:
    """Build a Scan from raw fields (poses as (x, y, θ) sequences or None)."""
    r = np.asarray(ranges, dtype=float)
    r.flags.writeable = False
    valid = valid_mask(r, range_min, range_max)
    valid.flags.writeable = False
    if intensities is not None:
        intensities = np.asarray(intensities, dtype=float)
        intensities.flags.writeable = False
    return Scan(stamp=float(stamp), ranges=r, angles=beam_angles(r.shape[0], float(angle_min), float(increment)),
                valid=valid, odom=None if odom is None else _pose(odom),
                laser_offset=IDENTITY if laser_offset is None else _pose(laser_offset),
                range_min=float(range_min), range_max=float(range_max), intensities=intensities,
                log_pose=None if log_pose is None else _pose(log_pose), index=index,
                duration=float(duration) if np.isfinite(duration) and duration > 0 else 0.0)


def with_odom(scan: Scan, pose) -> Scan:
    """The same scan with its odometry pose set (pose as (x, y, θ) or None)."""
    import dataclasses

    return dataclasses.replace(scan, odom=None if pose is None else _pose(pose))
