"""Local submaps: the points of several keyframes merged into one keyframe's frame.

Matching a new keyframe against the merged points of the last few keyframes (instead of one scan) gives
the matcher more structure and averages out single-scan noise; loop closures match a keyframe's local
submap against a submap around the old keyframe.

How many keyframes depends on whether loop closures run. With them, a short local map (a few keyframes)
gives the sharpest sequential edges and the loops bound the drift. Without them the local map is the only
memory the front end has: every match against a short map adds its small error to the chain, while a new
keyframe matched against the last tens of keyframes (metres of path) is placed relative to points that stay
put while the robot turns on the spot, drives back and forth or crosses a room. With loop closures on, such
a long map would blur the sequential edges, and a chain that is stiffer than its loops lets conflicting
loop closures tear an interval instead (benchmarks/generalization.py and benchmarks/radish.py measure both).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se2
from .preprocess import voxel_downsample


@dataclass(frozen=True)
class SubmapConfig:
    keyframes: int = field(default=5, metadata=dict(
        min=1, help="number of previous keyframes whose points form the submap a new keyframe is matched to"))
    keyframes_without_loops: int = field(default=50, metadata=dict(
        min=1, help="the same when loop closures are off (the local map is then all that bounds the drift)"))
    voxel: float = field(default=0.05, metadata=dict(
        min=0.0, help="metres: voxel size the merged submap is downsampled to"))


def merge(points: list[np.ndarray], poses: np.ndarray, frame_pose, voxel: float) -> np.ndarray:
    """Points of each keyframe (laser frame) mapped through its world pose into ``frame_pose``'s frame."""
    if not len(points):
        return np.zeros((0, 2))
    # one vectorised transform for all keyframes: the long local map of odometry-only runs merges 50
    # keyframes for every new one, and 50 small transforms cost more than the voxel grid
    rel = se2.compose(se2.inverse(frame_pose), np.asarray(poses, dtype=float).reshape(-1, 3))
    per_point = np.repeat(rel, [len(p) for p in points], axis=0)
    return voxel_downsample(se2.transform_points(per_point, np.concatenate(points)), voxel)
