"""Local submaps: the points of several keyframes merged into one keyframe's frame.

Matching a new keyframe against the merged points of the last few keyframes (instead of one scan) gives
the matcher more structure and averages out single-scan noise; loop closures match a keyframe's local
submap against a submap around the old keyframe.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import se2
from .preprocess import voxel_downsample


@dataclass(frozen=True)
class SubmapConfig:
    keyframes: int = field(default=5, metadata=dict(
        min=1, help="number of previous keyframes whose points form the submap a new keyframe is matched to"))
    voxel: float = field(default=0.05, metadata=dict(
        min=0.0, help="metres: voxel size the merged submap is downsampled to"))


def merge(points: list[np.ndarray], poses: np.ndarray, frame_pose, voxel: float) -> np.ndarray:
    """Points of each keyframe (laser frame) mapped through its world pose into ``frame_pose``'s frame."""
    frame_inv = se2.inverse(frame_pose)
    parts = [se2.transform_points(se2.compose(frame_inv, p), pts) for pts, p in zip(points, poses)]
    merged = np.concatenate(parts) if parts else np.zeros((0, 2))
    return voxel_downsample(merged, voxel)
