"""The outcome of one scan match (frozen)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class MatchResult:
    """``pose`` is target_T_source, (x, y, θ) with θ in (-π, π]; ``covariance`` is 3x3 in GTSAM Pose2 tangent order
    (x, y, θ), ready for ``noiseModel.Gaussian.Covariance`` on ``BetweenFactorPose2(target, source)``.

    ``condition_number`` is that of JᵀWJ after balancing θ by the scan's radius of gyration (so metres
    and radians compare); ``weak_direction`` is its weakest eigenvector mapped back to (x, y, θ) and
    normalised, or None when the match is not degenerate. ``weights`` are the final per-point weights
    (kernel × prior, 0 for points without a correspondence); ``dynamic`` marks points judged moving or
    outliers (no inlier correspondence, or a persistence prior below 0.5).
    """
    pose: np.ndarray
    covariance: np.ndarray
    inlier_ratio: float
    condition_number: float
    degenerate: bool
    weak_direction: np.ndarray | None
    converged: bool
    iterations: int
    weights: np.ndarray
    dynamic: np.ndarray
    cost_history: tuple = field(default=())
    sigma: float = float("nan")          # final robust residual scale (metres)
    searched: bool = False               # whether this solution started from the correlative search
    residuals: np.ndarray | None = None  # (N,) final residual per row dimension (m); inf: no match

    def pose_vector(self) -> np.ndarray:
        """A copy of ``pose``."""
        return np.array(self.pose, dtype=float)
