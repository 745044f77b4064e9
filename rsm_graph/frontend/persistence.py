"""Temporal persistence: which points of the current scan were also there in the last L scans?

Each current point is carried into every stored previous scan's frame (using the scans' poses) and the
previous scan testifies about it:

* **hit** – a previous return lies within ``radius``: the point persisted;
* **miss** – the two previous beams on either side of the point's bearing (each within
  ``beam_tolerance``) both reached *beyond* the point by more than ``radius``: the place where the point
  is now lay inside the free space between them, so it was free then;
* otherwise (occluded by something nearer, outside the previous field of view, no return) the previous
  scan says nothing.

With k hits and m misses, a static point is re-observed with probability p_s and a moving one with
p_d, so the Bernoulli log-likelihood ratio is LLR = k·log(p_s/p_d) + m·log((1−p_s)/(1−p_d)). A point
is dynamic when LLR < τ; κ = k/(k+m) is its persistence. The weight handed to ``match_scans`` as
``prior_weights`` is the posterior P(static | k, m) with an even prior, so points without evidence
get 0.5 (relative to confirmed static points near 1) and confirmed movers near 0.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .. import se2
from .config import PersistenceConfig


@dataclass(frozen=True, eq=False)
class PersistenceResult:
    hits: np.ndarray        # (N,) previous scans that re-observed the point
    misses: np.ndarray      # (N,) previous scans whose beams passed through it
    kappa: np.ndarray       # (N,) hits / (hits + misses); NaN where no scan testified
    llr: np.ndarray         # (N,) log-likelihood ratio static : dynamic
    weights: np.ndarray     # (N,) P(static | evidence), in [0, 1]: feed to match_scans(prior_weights=)
    dynamic: np.ndarray     # (N,) bool: llr < tau


def log_likelihood_ratio(hits, misses, p_s: float, p_d: float):
    """Bernoulli LLR of 'static' against 'dynamic' after ``hits`` re-observations and ``misses``."""
    hits = np.asarray(hits, dtype=float)
    misses = np.asarray(misses, dtype=float)
    return hits * np.log(p_s / p_d) + misses * np.log((1.0 - p_s) / (1.0 - p_d))


@dataclass(frozen=True, eq=False)
class _Stored:
    points: np.ndarray
    pose: np.ndarray
    tree: cKDTree
    bearing: np.ndarray   # sorted bearings of the points
    range: np.ndarray     # ranges in the same order


def _store(points, pose) -> _Stored:
    b = np.arctan2(points[:, 1], points[:, 0])
    order = np.argsort(b)
    return _Stored(points=points, pose=pose, tree=cKDTree(points), bearing=b[order],
                   range=np.hypot(points[:, 0], points[:, 1])[order])


def _testimony(prev: _Stored, q: np.ndarray, cfg: PersistenceConfig):
    """(hit, miss) booleans for points ``q`` already expressed in the previous scan's frame.

    A miss needs the two previous beams that straddle the point's bearing (each within
    ``beam_tolerance`` of it) to have both reached beyond it by more than ``radius``: the point lies inside
    the free wedge between them. One beam alone is not enough: next to the edge of a body a beam may pass
    just beside the point while its neighbour ends on the body, and that edge has not moved.
    """
    dist, _ = prev.tree.query(q, k=1, distance_upper_bound=cfg.radius)
    hit = np.isfinite(dist)
    miss = np.zeros(len(q), dtype=bool)
    rest = np.flatnonzero(~hit)   # a re-observed point is no miss: only the others need the beam test
    q = q[rest]
    b = np.arctan2(q[:, 1], q[:, 0])
    r = np.hypot(q[:, 0], q[:, 1])
    n = len(prev.bearing)
    j = np.searchsorted(prev.bearing, b)
    left, right = (j - 1) % n, j % n   # wraps round for a full-circle scanner
    close = ((np.abs(se2.wrap_angle(b - prev.bearing[left])) <= cfg.beam_tolerance)
             & (np.abs(se2.wrap_angle(prev.bearing[right] - b)) <= cfg.beam_tolerance))
    beyond = np.minimum(prev.range[left], prev.range[right]) > r + cfg.radius
    miss[rest] = close & beyond
    return hit, miss


def witness_counts(witness_points, witness_pose, points, poses, config: PersistenceConfig):
    """(hit, miss) booleans of ``points`` (N, 2) of other scans, each point in its own scan's frame with that
    scan's pose in ``poses`` (N, 3) world_T_laser, testified by the one scan ``witness_points`` taken at
    ``witness_pose``: the test :meth:`PersistenceFilter.evaluate` applies to each stored scan, here for the
    points of many scans at once (the labels of :func:`rsm_graph.tracking.dynamics.label_scans` ask every
    scan about the points of all the keyframes near it), with the same arithmetic point by point."""
    prev = _store(np.asarray(witness_points, dtype=float), se2.from_pose2(witness_pose))
    q = se2.transform_points(se2.between(prev.pose, np.asarray(poses, dtype=float)), points)
    return _testimony(prev, q, config)


class PersistenceFilter:
    """Keeps the last ``config.window`` scans (points in their own frame + pose) and scores new ones.

    ``update(points, pose)`` scores ``points`` (N, 2) of a scan taken at ``pose`` (world_T_laser,
    Pose2 or (x, y, θ)) against the stored scans, then stores it; ``evaluate`` only scores.
    """

    def __init__(self, config: PersistenceConfig | None = None):
        self.config = config or PersistenceConfig()
        self._history: deque[_Stored] = deque(maxlen=self.config.window)

    def __len__(self) -> int:
        return len(self._history)

    def reset(self) -> None:
        self._history.clear()

    def evaluate(self, points, pose) -> PersistenceResult:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.isfinite(pts).all():
            raise ValueError(f"points: expected a finite (N, 2) array, got shape {pts.shape}")
        pose = se2.from_pose2(pose)
        cfg = self.config
        hits = np.zeros(len(pts), dtype=int)
        misses = np.zeros(len(pts), dtype=int)
        for prev in self._history:
            q = se2.transform_points(se2.between(prev.pose, pose), pts)
            h, m = _testimony(prev, q, cfg)
            hits += h
            misses += m
        llr = log_likelihood_ratio(hits, misses, cfg.p_static, cfg.p_dynamic)
        with np.errstate(invalid="ignore", divide="ignore"):
            kappa = np.where(hits + misses > 0, hits / np.maximum(hits + misses, 1), np.nan)
        weights = 1.0 / (1.0 + np.exp(-np.clip(llr, -50.0, 50.0)))
        return PersistenceResult(hits=hits, misses=misses, kappa=kappa, llr=llr, weights=weights,
                                 dynamic=llr < cfg.tau)

    def add(self, points, pose) -> None:
        pts = np.array(points, dtype=float)   # a copy: the caller's array is never kept or modified
        if len(pts):
            self._history.append(_store(pts, se2.from_pose2(pose)))

    def update(self, points, pose) -> PersistenceResult:
        result = self.evaluate(points, pose)
        self.add(points, pose)
        return result
