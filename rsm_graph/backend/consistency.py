"""Consistency checks around the optimisation: loop closures that contradict each other (before), keyframe
intervals where the optimum tears the trajectory apart (after).

Sequential edges carry the robust kernel (so a bad match cannot bend the trajectory), which has a price:
when loop closures contradict each other, the optimiser can settle the conflict by giving up one
interval of the chain — the kept scan match *and* the odometry beside it both end up far beyond their
noise, and the trajectory jumps there. Nothing else in the run says so, so the run reports it.

An interval counts as torn only when it has a kept match: an interval bridged by odometry alone (its
match was dropped) is the fallback doing its job when loop closures override it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import se2
from ..chi2 import mahalanobis2
from ..graph import PoseGraph
from .graph import whitened_chi2
from .loop_closure import LoopClosureConfig, drift_covariance, gate_threshold


@dataclass(frozen=True)
class TornInterval:
    i: int  # keyframe before the tear
    j: int  # keyframe after it (i + 1)
    chi2: dict  # edge kind → whitened χ² at the optimum
    translation_m: float  # |optimised − matched| translation of i_T_j
    rotation_deg: float  # |optimised − matched| rotation of i_T_j


def torn_intervals(graph: PoseGraph, keys, poses, threshold: float) -> list[TornInterval]:
    """Intervals (i, i + 1) whose sequential edges — a match and whatever else joins the two keyframes
    directly — all exceed ``threshold`` (a χ² gate) at the optimum ``poses`` (rows in ``keys`` order)."""
    index = {k: n for n, k in enumerate(keys)}
    by_interval: dict[tuple[int, int], list] = {}
    for e in graph.edges:
        if e.kind != "loop" and e.j == e.i + 1 and e.i in index and e.j in index:
            by_interval.setdefault((e.i, e.j), []).append(e)
    out = []
    for (i, j), edges in sorted(by_interval.items()):
        match = next((e for e in edges if e.kind == "match"), None)
        if match is None:
            continue
        pi, pj = poses[index[i]], poses[index[j]]
        chi2 = {e.kind: whitened_chi2(e, pi, pj) for e in edges}
        if min(chi2.values()) > threshold:
            d = se2.between(match.measurement, se2.between(pi, pj))
            out.append(TornInterval(i, j, {k: round(float(v), 1) for k, v in chi2.items()},
                                    float(np.hypot(d[0], d[1])), float(np.degrees(abs(d[2])))))
    return out


def chain_poses(graph: PoseGraph, n: int) -> np.ndarray:
    """Keyframe poses from the sequential edges alone (the match where kept, else the odometry): what the
    front end says about keyframes close in the sequence, before any loop closure."""
    step: dict[int, np.ndarray] = {}
    for e in graph.edges:
        if e.j == e.i + 1 and e.kind != "loop" and (e.kind == "match" or e.i not in step):
            step[e.i] = e.measurement
    out = np.zeros((n, 3))
    for k in range(1, n):
        out[k] = se2.compose(out[k - 1], step.get(k - 1, np.zeros(3)))
    return out


def conflicting_loops(graph: PoseGraph, chain: np.ndarray, travelled: np.ndarray,
                      config: LoopClosureConfig) -> set[int]:
    """Indices (into graph.edges) of loop closures that contradict another loop closure nearby.

    Loop edges old_a→new_a and old_b→new_b whose ends are close along the path (≤ ``config.conflict_path``
    metres apart at both ends) close a cycle with two short stretches of the chain: z_a ∘ chain(new_a→new_b)
    ∘ z_b⁻¹ ∘ chain(old_b→old_a) must be the identity, within the loops' covariances plus the drift the
    loop-closure gate assumes over the two stretches, under that gate's χ² threshold. A pair that fails
    cannot both be right, and nothing local says which one is, so both are reported.
    """
    max_path, threshold = config.conflict_path, gate_threshold(config)
    loops = [(n, e) for n, e in enumerate(graph.edges) if e.kind == "loop"]
    loops.sort(key=lambda ne: travelled[ne[1].j])
    new_end = np.array([travelled[e.j] for _, e in loops])
    bad: set[int] = set()
    for a, (na, ea) in enumerate(loops):
        # only loops whose new ends are within max_path (sorted, so a window) can pair with this one
        for b in range(a + 1, int(np.searchsorted(new_end, new_end[a] + max_path, side="right"))):
            nb, eb = loops[b]
            p_old = abs(travelled[ea.i] - travelled[eb.i])
            if p_old > max_path:
                continue
            p_new = new_end[b] - new_end[a]
            cycle = se2.compose(se2.compose(ea.measurement, se2.between(chain[ea.j], chain[eb.j])),
                                se2.compose(se2.inverse(eb.measurement), se2.between(chain[eb.i], chain[ea.i])))
            cov = ea.covariance + eb.covariance + drift_covariance(p_old + p_new, config)
            if mahalanobis2(np.zeros(3), cycle, cov) > threshold:
                bad.update((na, nb))
    return bad
