"""Edge policy: what a scan match may contribute to the graph.

A match becomes a between-factor only if it is finite and its covariance positive definite (always
enforced, even with the policy off: nothing non-finite reaches GTSAM). With the policy on:
- a match that did not converge, or whose inlier ratio is below ``min_inlier_ratio``, is dropped
  (``low_inlier_action: drop``) or kept with its covariance scaled by ``inflate_factor``;
- a degenerate match (e.g. a featureless corridor) keeps its information across the weak direction but
  gets ``degenerate_sigma``² of extra variance *along* ``weak_direction`` only, so the wheel-odometry
  factor fills in the direction the scans cannot observe.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

ACTIONS = ("keep", "drop", "inflate", "degenerate")


@dataclass(frozen=True)
class EdgePolicyConfig:
    enabled: bool = field(default=True, metadata=dict(help="apply the edge policy (off: keep every finite match)"))
    min_inlier_ratio: float = field(default=0.5, metadata=dict(
        min=0.0, max=1.0, help="matches with a lower inlier ratio are dropped or inflated"))
    low_inlier_action: Literal["drop", "inflate"] = field(default="drop", metadata=dict(
        help="what to do with a low-inlier or non-converged match"))
    inflate_factor: float = field(default=100.0, metadata=dict(
        min=1.0, help="covariance multiplier for low-inlier matches when low_inlier_action is inflate"))
    degenerate_sigma: float = field(default=1.0, metadata=dict(
        positive=True, help="std added along the weak direction of a degenerate match (m or rad)"))


@dataclass(frozen=True)
class EdgeDecision:
    action: str  # one of ACTIONS
    covariance: np.ndarray | None  # None when dropped
    reason: str = ""


def _is_pd(cov: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(cov)) and np.linalg.eigvalsh(0.5 * (cov + cov.T))[0] > 0)


def decide(pose, covariance, inlier_ratio: float, degenerate: bool, weak_direction, converged: bool,
           config: EdgePolicyConfig) -> EdgeDecision:
    """Decide the fate of one match (pose as (x, y, θ))."""
    pose = np.asarray(pose, dtype=float)
    cov = np.asarray(covariance, dtype=float)
    if not np.all(np.isfinite(pose)) or cov.shape != (3, 3) or not _is_pd(cov):
        return EdgeDecision("drop", None, "non-finite pose or covariance not positive definite")
    cov = 0.5 * (cov + cov.T)
    if not config.enabled:
        return EdgeDecision("keep", cov)
    if not converged or not np.isfinite(inlier_ratio) or inlier_ratio < config.min_inlier_ratio:
        why = "not converged" if not converged else f"inlier ratio {inlier_ratio:.2f} < {config.min_inlier_ratio}"
        if config.low_inlier_action == "drop":
            return EdgeDecision("drop", None, why)
        return EdgeDecision("inflate", cov * config.inflate_factor, why)
    if degenerate and weak_direction is not None:
        d = np.asarray(weak_direction, dtype=float).reshape(3)
        norm = np.linalg.norm(d)
        if np.isfinite(norm) and norm > 0:
            d = d / norm
            return EdgeDecision("degenerate", cov + config.degenerate_sigma ** 2 * np.outer(d, d),
                                "degenerate: inflated along the weak direction")
    return EdgeDecision("keep", cov)
