"""Loop closures: candidate search on the current estimate, verification, and a Mahalanobis gate.

Candidates for a new keyframe i are old keyframes j within ``search_radius`` of it (current estimate)
that lie at least ``min_travel`` metres back along the path (so that the sequential matches do not
count as loops). Each candidate is verified by matching i's local submap against a submap around j
with the correlative search enabled (global within the search window), then accepted only if the
robust match converged with a high inlier ratio, is not degenerate, and agrees with the current
estimate within a χ² gate whose covariance is the match covariance plus the drift the estimate may
have accumulated over the path between j and i.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .. import chi2
from ..chi2 import mahalanobis2

GATE_PROBABILITIES = (0.9, 0.95, 0.99, 0.999)


@dataclass(frozen=True)
class LoopClosureConfig:
    enabled: bool = field(default=True, metadata=dict(help="search for and add loop closures"))
    search_radius: float = field(default=4.0, metadata=dict(
        positive=True, help="metres: old keyframes this close to the new one (current estimate) are candidates"))
    min_travel: float = field(default=10.0, metadata=dict(
        min=0.0, help="metres of path between two keyframes before they may form a loop closure"))
    every: int = field(default=3, metadata=dict(
        min=1, help="search for loop closures at every n-th keyframe"))
    max_candidates: int = field(default=2, metadata=dict(
        min=1, help="candidates verified per search (nearest first, mutually spaced), each independently "
                    "against the current estimate (all of them, even after one is accepted, unless tracking: a second "
                    "loop closure to a different place guards against one wrong one)"))
    submap_keyframes: int = field(default=5, metadata=dict(
        min=0, help="keyframes on either side of the old keyframe merged into the loop target submap"))
    min_inlier_ratio: float = field(default=0.6, metadata=dict(
        min=0.0, max=1.0, help="a loop match needs at least this inlier ratio"))
    gate_probability: float = field(default=0.999, metadata=dict(
        help="χ² gate (3 dof) on the disagreement with the current estimate: 0.9, 0.95, 0.99 or 0.999"))
    drift_per_m: float = field(default=0.05, metadata=dict(
        positive=True, help="metres of translation drift per metre of path assumed by the gate"))
    drift_deg_per_m: float = field(default=0.5, metadata=dict(
        positive=True, help="degrees of heading drift per metre of path assumed by the gate"))
    search_window_xy: float = field(default=1.5, metadata=dict(
        positive=True, help="metres: half-width of the correlative search around the predicted loop pose"))
    max_search_radius: float = field(default=10.0, metadata=dict(
        positive=True, help="metres: cap of the candidate radius, which grows by 3 drift sigmas with the path "
                            "travelled since the last accepted loop closure"))
    max_search_window_xy: float = field(default=4.0, metadata=dict(
        positive=True, help="metres: cap of the correlative search half-width, which grows likewise"))
    search_resolution: float = field(default=0.05, metadata=dict(
        positive=True, help="metres: cell of the loop-closure correlative search (its coarse level is 4 cells). "
                            "Coarser is faster but blurs the alignment, and a coarse alignment is easier to accept "
                            "wrongly"))
    search_window_theta: float = field(default=20.0, metadata=dict(
        positive=True, help="degrees: half-width of the correlative search in heading"))
    search: Literal["coarse_to_fine", "branch_bound"] = field(default="coarse_to_fine", metadata=dict(
        help="the loop-closure correlative search (matcher.search_method): coarse_to_fine rescans the best few "
             "poses of a coarser grid; branch_bound finds the best pose of the finest grid itself (exact, over "
             "grids kept per loop target, but its bounds are loose on a one-cell likelihood field: slower)"))
    retry_after: float = field(default=3.0, metadata=dict(
        min=0.0, help="metres of path before an old keyframe whose verification failed is a candidate again; "
                      "meanwhile the search moves on to the next-nearest places (after drift the nearest "
                      "place in the estimate is often not the one the robot is at); 0: always nearest first"))
    conflict_path: float = field(default=5.0, metadata=dict(
        min=0.0, help="metres: before the final optimisation, every two loop closures whose ends lie within this "
                      "path length of each other (at both ends) are checked against each other through the short "
                      "stretches of chain between them; pairs that cannot both hold are both removed (nothing local "
                      "says which one is wrong, and left in, the optimiser tears the chain between them); 0: off"))
    optimize_every: int = field(default=50, metadata=dict(
        min=1, help="re-optimise the graph after this many accepted loop closures"))
    reoptimize_xy: float = field(default=0.2, metadata=dict(
        positive=True, help="metres: a new loop closure disagreeing with the estimate by more than this (or "
                            "reoptimize_deg) triggers an immediate re-optimisation, so that later candidates are "
                            "searched around the corrected estimate"))
    reoptimize_deg: float = field(default=2.0, metadata=dict(positive=True, help="degrees (see reoptimize_xy)"))
    reoptimizer: Literal["isam2", "lm"] = field(default="isam2", metadata=dict(
        help="the re-optimisations while the scans come in: isam2 adds only what is new since the last one "
             "(cost linear in the log's length); lm solves the whole graph in batch each time (quadratic). "
             "The final optimisation is always the batch backend.optimizer"))

    def __post_init__(self):
        if self.gate_probability not in GATE_PROBABILITIES:
            raise ValueError(f"gate_probability must be one of {sorted(GATE_PROBABILITIES)}")


def gate_threshold(config: LoopClosureConfig) -> float:
    return chi2.quantile(config.gate_probability)


def search_extent(unanchored: float, config: LoopClosureConfig) -> tuple[float, float]:
    """(candidate radius, correlative window half-width) in metres after ``unanchored`` metres of path
    since the last accepted loop closure: both grow by 3 σ of the assumed drift, up to their caps, so a
    loop is still found when the estimate has drifted further than the base radius."""
    extra = 3.0 * config.drift_per_m * max(unanchored, 0.0)
    return (min(config.search_radius + extra, max(config.max_search_radius, config.search_radius)),
            min(max(config.search_window_xy, extra), max(config.max_search_window_xy, config.search_window_xy)))


def candidates(i: int, poses: np.ndarray, travelled: np.ndarray, config: LoopClosureConfig,
               spacing: int = 1, radius: float | None = None, set_aside=()) -> list[int]:
    """Old keyframe indices to try for keyframe ``i`` (nearest first, at least ``spacing`` apart).

    ``poses`` (K, 3) current estimates, ``travelled`` (K,) cumulative path length at each keyframe;
    ``radius`` overrides ``config.search_radius`` (see :func:`search_extent`). Old keyframes closer than
    ``spacing`` to one in ``set_aside`` (candidates that failed verification a moment ago) are skipped.
    """
    radius = config.search_radius if radius is None else radius
    old = np.nonzero(travelled[: i + 1] <= travelled[i] - config.min_travel)[0]
    if len(old) == 0:
        return []
    return spaced_nearest(poses[old], poses[i], radius, spacing, config.max_candidates, old, set_aside)


def spaced_nearest(poses: np.ndarray, at, radius: float, spacing: int, limit: int, ids=None,
                   set_aside=()) -> list[int]:
    """Ids of ``poses`` (ids: ``ids``, default their positions) within ``radius`` of ``at``, nearest first,
    at least ``spacing`` apart and ``spacing`` from every id in ``set_aside``, at most ``limit`` of them."""
    ids = np.arange(len(poses)) if ids is None else np.asarray(ids)
    d = np.hypot(*(np.asarray(poses)[:, :2] - np.asarray(at)[:2]).T)
    near = ids[d <= radius]
    order = near[np.argsort(d[d <= radius], kind="stable")]
    aside = np.asarray(sorted(set_aside), dtype=int)
    chosen: list[int] = []
    for j in order:
        if len(aside) and np.min(np.abs(aside - int(j))) < spacing:
            continue
        if all(abs(int(j) - c) >= spacing for c in chosen):
            chosen.append(int(j))
        if len(chosen) == limit:
            break
    return chosen


def drift_covariance(path_length: float, config: LoopClosureConfig) -> np.ndarray:
    s_xy = config.drift_per_m * path_length
    s_th = np.radians(config.drift_deg_per_m) * path_length
    return np.diag([s_xy ** 2, s_xy ** 2, s_th ** 2])


#: why a loop closure was rejected (``LoopDecision.code``)
REASONS = ("not_converged", "degenerate", "inlier_ratio", "gate")


@dataclass(frozen=True)
class LoopDecision:
    accepted: bool
    reason: str  # for people
    chi2: float = float("nan")
    covariance: np.ndarray | None = None  # the loop edge's covariance when accepted
    code: str = "accepted"  # "accepted" or one of REASONS


def verify(match, predicted, path_length: float, config: LoopClosureConfig,
           degenerate_sigma: float | None = None) -> LoopDecision:
    """Accept or reject a verified match (a MatchResult of i's submap against j's) of pose j_T_i.

    A degenerate match (a corridor seen twice) is rejected unless ``degenerate_sigma`` is given: then it
    is kept with that much extra std along its weak direction (as the edge policy does for sequential
    matches), so it constrains only what it observes — e.g. the corridor's heading and lateral offset.
    """
    pose = np.asarray(match.pose, dtype=float)
    cov = np.asarray(match.covariance, dtype=float)
    if not (match.converged and np.all(np.isfinite(pose)) and np.all(np.isfinite(cov))):
        return LoopDecision(False, "match did not converge", code="not_converged")
    if match.degenerate:
        d = getattr(match, "weak_direction", None)
        if degenerate_sigma is None or d is None or not np.all(np.isfinite(d)):
            return LoopDecision(False, "degenerate match", code="degenerate")
        d = np.asarray(d, dtype=float) / np.linalg.norm(d)
        cov = cov + degenerate_sigma ** 2 * np.outer(d, d)
    if not match.inlier_ratio >= config.min_inlier_ratio:
        return LoopDecision(False, f"inlier ratio {match.inlier_ratio:.2f} < {config.min_inlier_ratio}",
                            code="inlier_ratio")
    chi2 = mahalanobis2(predicted, pose, cov + drift_covariance(path_length, config))
    if not chi2 <= gate_threshold(config):
        return LoopDecision(False, f"Mahalanobis gate: chi2 {chi2:.1f} > {gate_threshold(config):.1f}", chi2,
                            code="gate")
    return LoopDecision(True, "accepted", chi2, 0.5 * (cov + cov.T))
