"""χ² with 3 degrees of freedom: the gates of every SE(2) consistency check, and the squared Mahalanobis
norm they compare with them.

An SE(2) disagreement between a prediction and a measurement is the tangent vector
e = Log(predicted⁻¹ ∘ measured) (GTSAM's BetweenFactor error, (x, y, θ) order); under Gaussian noise
of covariance Σ, eᵀ Σ⁻¹ e is χ²-distributed with 3 degrees of freedom, so a gate at probability p is
its p-quantile. Used by the loop-closure gate, the conflicting-loop and torn-interval checks, the
match/odometry fusion and the kernel study.
"""
from __future__ import annotations

import numpy as np

from . import se2

#: quantiles of χ²(3) (scipy.stats.chi2.ppf(p, 3); pinned by a test)
QUANTILES = {0.5: 2.3659738843753377, 0.9: 6.251388631170325, 0.95: 7.814727903251179,
             0.99: 11.344866730144373, 0.999: 16.26623619623813}


def upper_quantile(q: float, dof: int = 3) -> float:
    """x with P(X > x) = q for X ~ χ²(dof), any q and dof (scipy.stats.chi2.isf's formula; scipy.stats
    itself is slow to import): the gates of family-wise tests, at 1 % / L for L loop closures."""
    from scipy.special import gammainccinv

    return float(2.0 * gammainccinv(0.5 * dof, q))


def quantile(p: float) -> float:
    """The p-quantile of χ²(3) for one of the tabulated probabilities."""
    if p not in QUANTILES:
        raise ValueError(f"χ² probability must be one of {sorted(QUANTILES)}, got {p!r}")
    return QUANTILES[p]


def mahalanobis2(reference, pose, covariance) -> float:
    """eᵀ Σ⁻¹ e of e = Log(reference⁻¹ ∘ pose), Σ = ``covariance`` (x, y, θ)."""
    err = se2.log(se2.between(reference, pose))
    return float(err @ np.linalg.solve(covariance, err))


def mahalanobis2_information(reference, pose, information) -> np.ndarray:
    """eᵀ I e of e = Log(reference⁻¹ ∘ pose) per row, for stacks of poses (N, 3) and information
    matrices (N, 3, 3)."""
    e = se2.log(se2.between(reference, pose))
    return np.einsum("ni,nij,nj->n", e, information, e)
