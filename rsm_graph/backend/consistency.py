"""A posteriori check of the optimum: keyframe intervals where the trajectory is torn apart.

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
from .graph import PoseGraph, whitened_chi2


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
