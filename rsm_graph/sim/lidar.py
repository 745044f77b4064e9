"""A ray-cast 2D LiDAR: beams over a field of view, range noise, dropouts, a maximum range.

Like the real sensors in the Freiburg/Radish logs, a beam with no return (nothing within ``range_max``,
or a dropout) is *reported* as ``range_max``; readers treat that value as "no return". Scans are taken
instantaneously (no motion distortion within a sweep) from the laser pose = robot pose ∘ mounting offset.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se2
from .geometry import NO_HIT, raycast


@dataclass(frozen=True)
class LidarConfig:
    beams: int = field(default=360, metadata=dict(min=2, max=10000, help="beams per scan"))
    fov_deg: float = field(default=270.0, metadata=dict(min=1.0, max=360.0,
                                                        help="field of view, centred on the laser's x axis (deg)"))
    rate_hz: float = field(default=10.0, metadata=dict(min=0.1, max=100.0, help="scans per second"))
    range_min: float = field(default=0.05, metadata=dict(min=0.0, help="shortest valid range (m)"))
    range_max: float = field(default=20.0, metadata=dict(min=0.5, max=200.0,
                                                         help="longest range; no return is reported as this value (m)"))
    range_noise: float = field(default=0.01, metadata=dict(min=0.0, max=1.0,
                                                           help="range noise standard deviation (m)"))
    dropout: float = field(default=0.01, metadata=dict(
        min=0.0, max=1.0, help="probability that a return is lost (reported as range_max)"))
    offset: tuple[float, float, float] = field(default=(0.2, 0.0, 0.0), metadata=dict(
        help="mounting offset base_T_laser [x (m), y (m), yaw (deg)]"))

    def angles(self) -> np.ndarray:
        """Beam angles in the laser frame (rad), evenly spaced from -fov/2 to +fov/2 inclusive."""
        half = np.deg2rad(self.fov_deg) / 2.0
        return np.linspace(-half, half, self.beams)

    def offset_pose(self) -> np.ndarray:
        """base_T_laser as (x, y, θ rad)."""
        x, y, yaw = self.offset
        return np.array([x, y, np.deg2rad(yaw)])

    def resolution_deg(self) -> float:
        return self.fov_deg / (self.beams - 1)


def measure(cfg: LidarConfig, pose, segments: np.ndarray, circles: np.ndarray,
            moving_segments: np.ndarray, moving_circles: np.ndarray, rng: np.random.Generator):
    """One scan from ``pose`` (world_T_laser).

    ``moving_segments`` / ``moving_circles`` are boolean masks over ``segments`` / ``circles`` marking
    the shapes of moving bodies. Returns ``(ranges (B,), on_mover (B,) bool)``: the reported ranges
    (rounded to the millimetre, as logs store them) and which returns came from a moving body.
    """
    angles = cfg.angles() + pose[2]
    true_r, hit = raycast(pose[:2], angles, segments, circles, cfg.range_max)
    # the ray caster indexes segments first, then circles
    moving = np.concatenate([np.asarray(moving_segments, bool), np.asarray(moving_circles, bool)])
    on_mover = np.zeros(len(angles), bool)
    returned = hit != NO_HIT
    on_mover[returned] = moving[hit[returned]]
    ranges = true_r + rng.normal(0.0, cfg.range_noise, size=len(angles))
    lost = rng.random(len(angles)) < cfg.dropout
    no_return = ~np.isfinite(true_r) | lost | (ranges >= cfg.range_max)
    ranges = np.where(no_return, cfg.range_max, np.maximum(ranges, 0.0))
    on_mover &= ~no_return
    return np.round(ranges, 3), on_mover


def laser_pose(base_pose, cfg: LidarConfig) -> np.ndarray:
    """world_T_laser = world_T_base ∘ base_T_laser, for one pose (3,) or a stack (N, 3)."""
    return se2.compose(base_pose, cfg.offset_pose())
