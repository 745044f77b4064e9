"""Loop closures between linked sessions: the ordinary loop-closure search, now that there is a guess.

The global place search (:mod:`.place_search`) ties two sessions together with the few place matches that
agreed; within one session, every revisit of a place gives loop closures. Once the sessions share one
frame (the joint graph solved with the place matches), their keyframes are searched for each other the
way the loop closer of a run searches a new keyframe's past (:mod:`.loop_closure`):

* every ``every``-th keyframe i of the later session is a query; its local map (its last
  ``submap.keyframes`` keyframes, in i's frame) is matched against submaps (``submap_keyframes`` either
  side) around keyframes j of the earlier session that lie within the candidate radius of i in the joint
  estimate, nearest first, ``max_candidates`` of them, mutually spaced;
* the uncertainty of the relative estimate of i and j is the drift along the path from the nearest tie
  between the two sessions (a place match, or a cross-session loop closure accepted before): the path
  from the tie to j in the one session plus from the tie to i in the other. It sets the candidate radius
  and the correlative window (:func:`.loop_closure.search_extent`) and the χ² gate
  (:func:`.loop_closure.verify`, the same gate, inlier ratio and degeneracy rules as in a run).

Accepted matches become loop edges between the sessions; the caller re-solves the joint graph and, as a
run does after its final optimisation, drops loop edges the optimum rejects.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import se2
from . import loop_closure


@dataclass(frozen=True)
class CrossLoop:
    """A verified loop closure between keyframe ``j`` of one session and ``i`` of another (joint keys):
    measurement j_T_i with its covariance."""
    j: int
    i: int
    pose: np.ndarray
    covariance: np.ndarray
    chi2: float
    inlier_ratio: float


@dataclass(frozen=True)
class SessionKeyframes:
    """One session's keyframes in the joint graph: first joint key, poses (joint estimate), points
    (preprocessed, laser frame) and path length at each keyframe."""
    offset: int
    poses: np.ndarray
    points: tuple
    travelled: np.ndarray


def session_keyframes(offset: int, poses, scans, config) -> SessionKeyframes:
    """The SessionKeyframes of a session whose keyframe ``scans`` have joint estimates ``poses``."""
    from ..tracking.preprocess import scan_points, voxel_downsample

    poses = np.asarray(poses, float)
    pts = tuple(voxel_downsample(scan_points(s, config.preprocess), config.preprocess.voxel) for s in scans)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    return SessionKeyframes(offset, poses, pts, np.concatenate([[0.0], np.cumsum(steps)]))


def _local(kf: SessionKeyframes, lo: int, hi: int, frame: int, voxel: float) -> np.ndarray:
    from ..tracking.submap import merge

    lo, hi = max(0, lo), min(len(kf.points), hi)
    return merge(list(kf.points[lo:hi]), kf.poses[lo:hi], kf.poses[frame], voxel)


def cross_loops(old: SessionKeyframes, new: SessionKeyframes, ties, config) -> tuple[list, dict]:
    """Verified loop closures between the keyframes of session ``old`` and session ``new`` (both in one
    frame), given ``ties``: (old keyframe, new keyframe) pairs (local indices) already tying them →
    (CrossLoop list, counts: tried / accepted / rejected by reason)."""
    from ..frontend.correspondences import prepare_target
    from ..frontend.matcher import match_scans

    lc, ep = config.loop_closure, config.edge_policy
    degenerate_sigma = ep.degenerate_sigma if ep.enabled else None
    base = dataclasses.replace(config.matcher, search_window_theta=float(np.radians(lc.search_window_theta)),
                               search_resolution=lc.search_resolution)
    ties = list(ties)
    targets: dict[int, object] = {}
    out, counts = [], {"tried": 0, "accepted": 0, "rejected": {}}
    if not ties:
        return out, counts
    for i in range(0, len(new.poses), lc.every):
        # candidates by the drift of the new session since its nearest tie; window and gate per candidate
        # by the drift along both paths (from the tie to j, and from the tie to i)
        radius, _ = loop_closure.search_extent(min(abs(new.travelled[i] - new.travelled[b]) for _, b in ties), lc)
        cands = loop_closure.spaced_nearest(old.poses, new.poses[i], radius, max(1, lc.submap_keyframes),
                                              lc.max_candidates)
        if not cands:
            continue
        source = _local(new, i - config.submap.keyframes + 1, i + 1, i, config.submap.voxel)
        if len(source) < config.preprocess.min_points:
            continue
        for j in cands:
            if j not in targets:
                pts = _local(old, j - lc.submap_keyframes, j + lc.submap_keyframes + 1, j, config.submap.voxel)
                targets[j] = prepare_target(pts, base) if len(pts) >= config.preprocess.min_points else None
            if targets[j] is None:
                continue
            path_ji = min(abs(old.travelled[j] - old.travelled[a]) + abs(new.travelled[i] - new.travelled[b])
                          for a, b in ties)
            matcher = dataclasses.replace(base, search_window_xy=loop_closure.search_extent(path_ji, lc)[1])
            predicted = se2.between(old.poses[j], new.poses[i])
            counts["tried"] += 1
            m = match_scans(source, targets[j], initial_guess=predicted, config=matcher, initial_search="always")
            verdict = loop_closure.verify(m, predicted, path_ji, lc, degenerate_sigma)
            if not verdict.accepted:
                counts["rejected"][verdict.code] = counts["rejected"].get(verdict.code, 0) + 1
                continue
            counts["accepted"] += 1
            out.append(CrossLoop(old.offset + j, new.offset + i, np.asarray(m.pose, float), verdict.covariance,
                                 float(verdict.chi2), float(m.inlier_ratio)))
            ties.append((j, i))
    return out, counts
