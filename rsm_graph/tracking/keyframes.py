"""Keyframe selection by travelled distance, turned angle and elapsed time since the last keyframe."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class KeyframeConfig:
    distance: float = field(default=0.3, metadata=dict(
        min=0.0, help="metres travelled (odometry) since the last keyframe that make a new keyframe"))
    angle: float = field(default=10.0, metadata=dict(
        min=0.0, help="degrees turned since the last keyframe that make a new keyframe"))
    time: float = field(default=10.0, metadata=dict(
        min=0.0, help="seconds since the last keyframe that make a new keyframe (0: no time limit)"))


def is_keyframe(rel_motion, dt: float, config: KeyframeConfig) -> bool:
    """``rel_motion`` = last_keyframe_T_scan (x, y, θ) from odometry; ``dt`` seconds since it."""
    rel = np.asarray(rel_motion, dtype=float)
    return bool(np.hypot(rel[0], rel[1]) >= config.distance
                or abs(np.degrees(rel[2])) >= config.angle
                or (config.time > 0 and dt >= config.time))
