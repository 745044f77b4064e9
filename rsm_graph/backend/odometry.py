"""Wheel-odometry between-factors: a motion-proportional noise model (weak by design).

Odometry is the fallback that keeps the graph connected where scan matching fails and fills in the
directions a degenerate match cannot observe; its noise grows with the distance driven and the angle
turned, in the spirit of the classic odometry motion model (Thrun et al., Probabilistic Robotics §5.4).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class OdometryConfig:
    sigma_xy: float = field(default=0.02, metadata=dict(positive=True, help="metres: translation std floor"))
    sigma_xy_per_m: float = field(default=0.1, metadata=dict(
        min=0.0, help="translation std per metre driven"))
    sigma_theta: float = field(default=0.5, metadata=dict(positive=True, help="degrees: heading std floor"))
    sigma_theta_per_rad: float = field(default=0.1, metadata=dict(
        min=0.0, help="heading std per radian turned"))
    sigma_theta_per_m: float = field(default=2.0, metadata=dict(
        min=0.0, help="degrees of heading std per metre driven"))
    missing_sigma: float = field(default=10.0, metadata=dict(
        positive=True, help="std (m and rad) of the identity factor used where a log has no odometry and a "
                            "match failed, so that the graph stays connected"))


def covariance(rel_motion, config: OdometryConfig) -> np.ndarray:
    """Diagonal covariance (x, y, θ) of an odometry increment ``rel_motion`` = (dx, dy, dθ)."""
    rel = np.asarray(rel_motion, dtype=float)
    dist = float(np.hypot(rel[0], rel[1]))
    s_xy = config.sigma_xy + config.sigma_xy_per_m * dist
    s_th = (np.radians(config.sigma_theta) + config.sigma_theta_per_rad * abs(float(rel[2]))
            + np.radians(config.sigma_theta_per_m) * dist)
    return np.diag([s_xy ** 2, s_xy ** 2, s_th ** 2])


def missing_covariance(config: OdometryConfig) -> np.ndarray:
    return np.eye(3) * config.missing_sigma ** 2
