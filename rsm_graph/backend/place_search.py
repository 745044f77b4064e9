"""Global place search between two finished sessions: where does session S lie in session L's frame?

There is no initial guess between two sessions (each has its own odometry frame), so the search is global:

1. **Queries and places.** Submaps of S (a keyframe with its ``submap_keyframes`` neighbours on either
   side, in its own frame) at evenly spread keyframes are the queries; submaps of L spaced about one
   search window apart along its path are the places.
2. **Match.** Each query is matched against each place with the correlative search over the whole
   window around the place's keyframe (``max_search_window_xy``) and every heading (±180°), then refined
   by the robust matcher. A match counts when it converged, is not degenerate and keeps the loop
   closure's inlier ratio; the best such match of a query is its hypothesis for the transform L_T_S.
3. **Consensus.** One match in a repetitive building can be wrong; two matches at different places that
   agree on L_T_S are unlikely to be wrong in the same way. Two hypotheses agree when one predicts the
   other's match within the loop-closure χ² gate, with the two match covariances plus the drift the
   sessions may have accumulated along the path between the matched places (the gate of
   :func:`.loop_closure.verify`). The largest set of mutually agreeing hypotheses from different queries
   links the sessions when it holds at least :data:`MIN_SUPPORT` of them; otherwise they are not linked.

The queries are tried in an order spread over S (first, last, middle, quarters, …) and the search stops
as soon as a link is established, so a session that overlaps L is usually linked after a few queries.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import se2
from ..chi2 import mahalanobis2
from .loop_closure import drift_covariance, gate_threshold

#: hypotheses from distinct queries that must agree on the transform before two sessions are linked
MIN_SUPPORT = 2
#: queries tried at most (spread over the session): bounds the cost of a session that overlaps nothing
MAX_QUERIES = 16
_THIN = 0.05  # metres: submap points are thinned to one per cell of this size


@dataclass(frozen=True)
class PlaceMatch:
    """A match of S's keyframe ``query`` against L's keyframe ``place``: measurement place_T_query."""
    query: int
    place: int
    pose: np.ndarray
    covariance: np.ndarray
    inlier_ratio: float
    transform: np.ndarray  # the L_T_S it implies


@dataclass(frozen=True)
class Link:
    """The outcome of the search: ``transform`` L_T_S (None: not linked), the agreeing matches, and counts."""
    transform: np.ndarray | None
    matches: tuple  # of PlaceMatch, the agreeing set
    queries_tried: int
    hypotheses: int  # queries that produced a counted match
    reason: str


def submap(poses, scans, k: int, half: int) -> np.ndarray:
    """Points of keyframes k-half..k+half (laser poses ``poses``, their ``scans``) in keyframe k's frame."""
    parts = []
    for m in range(max(0, k - half), min(len(scans), k + half + 1)):
        parts.append(se2.transform_points(se2.between(poses[k], poses[m]), scans[m].points()))
    pts = np.vstack(parts)
    cells = np.floor(pts / _THIN).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return pts[np.sort(first)]


def spread_order(n: int) -> list[int]:
    """0..n-1 ordered so that every prefix is spread over the range (ends, middle, quarters, …)."""
    if n <= 0:
        return []
    order, seen = [], set()
    step = n
    while step >= 1 and len(order) < n:
        for k in range(0, n, step):
            if k not in seen:
                seen.add(k)
                order.append(k)
        if n - 1 not in seen:
            seen.add(n - 1)
            order.append(n - 1)
        step //= 2
    return order


def _places(travelled, spacing: float) -> list[int]:
    """Keyframes about ``spacing`` metres apart along the path (the first included)."""
    out, last = [], -np.inf
    for k, d in enumerate(travelled):
        if d - last >= spacing:
            out.append(k)
            last = d
    return out


def _travelled(poses) -> np.ndarray:
    steps = np.hypot(*np.diff(np.asarray(poses)[:, :2], axis=0).T)
    return np.concatenate([[0.0], np.cumsum(steps)])


def find_link(L, S, config) -> Link:
    """Search session S (a RunResult) in session L (a RunResult) with the PipelineConfig ``config``."""
    from ..frontend.correspondences import prepare_target
    from ..frontend.matcher import match_scans

    lc = config.loop_closure
    half = lc.submap_keyframes
    window = max(lc.max_search_window_xy, lc.search_window_xy)
    matcher = dataclasses.replace(config.matcher, search_window_xy=window, search_window_theta=float(np.pi),
                                  search_resolution=2 * lc.search_resolution)
    lp, sp = np.asarray(L.keyframe_poses), np.asarray(S.keyframe_poses)
    lt, st = _travelled(lp), _travelled(sp)
    places = []
    for j in _places(lt, window):
        pts = submap(lp, L.keyframe_scans, j, half)
        if len(pts) >= config.preprocess.min_points:
            places.append((j, prepare_target(pts, matcher)))
    q_all = list(range(0, len(sp), max(1, 2 * half + 1)))
    queries = [q_all[k] for k in spread_order(len(q_all))][:MAX_QUERIES]
    hyps: list[PlaceMatch] = []
    tried = 0
    for i in queries:
        src = submap(sp, S.keyframe_scans, i, half)
        if len(src) < config.preprocess.min_points:
            continue
        tried += 1
        best = None
        for j, target in places:
            m = match_scans(src, target, initial_guess=np.zeros(3), config=matcher, initial_search="always")
            if not (m.converged and not m.degenerate and m.inlier_ratio >= lc.min_inlier_ratio
                    and np.all(np.isfinite(m.covariance))):
                continue
            if best is None or m.inlier_ratio > best[1].inlier_ratio:
                best = (j, m)
        if best is None:
            continue
        j, m = best
        cov = 0.5 * (m.covariance + m.covariance.T)
        hyps.append(PlaceMatch(i, j, np.asarray(m.pose, float), cov, float(m.inlier_ratio),
                               se2.compose(se2.compose(lp[j], m.pose), se2.inverse(sp[i]))))
        agreeing = consensus(hyps, lp, sp, lt, st, lc)
        if len(agreeing) >= MIN_SUPPORT:
            return Link(_mean_transform(agreeing), tuple(agreeing), tried, len(hyps),
                        f"{len(agreeing)} place matches agree")
    agreeing = consensus(hyps, lp, sp, lt, st, lc)
    why = (f"no place match of {tried} queries against {len(places)} places" if not hyps else
           f"{len(hyps)} place match(es) from {tried} queries, at most {len(agreeing)} agreeing "
           f"(need {MIN_SUPPORT})")
    return Link(None, tuple(agreeing), tried, len(hyps), why)


def agree(a: PlaceMatch, b: PlaceMatch, lp, sp, lt, st, lc) -> bool:
    """Whether ``a``'s transform predicts ``b``'s match within the loop-closure gate."""
    predicted = se2.compose(se2.compose(se2.inverse(lp[b.place]), a.transform), sp[b.query])
    path = abs(lt[b.place] - lt[a.place]) + abs(st[b.query] - st[a.query])
    cov = a.covariance + b.covariance + drift_covariance(path, lc)
    return bool(mahalanobis2(predicted, b.pose, cov) <= gate_threshold(lc))


def consensus(hyps, lp, sp, lt, st, lc) -> list:
    """The largest set of hypotheses that all agree with one of them (distinct queries by construction)."""
    best: list = []
    for a in hyps:
        group = [b for b in hyps if b is a or (agree(a, b, lp, sp, lt, st, lc) and agree(b, a, lp, sp, lt, st, lc))]
        if len(group) > len(best):
            best = group
    return best


def _mean_transform(matches) -> np.ndarray:
    """The transform of the match with the highest inlier ratio (the optimiser refines it with all)."""
    return max(matches, key=lambda m: m.inlier_ratio).transform
