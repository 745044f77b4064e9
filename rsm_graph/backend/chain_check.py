"""A chain that cannot tear silently: keyframe steps of the optimum that nothing supports.

Between consecutive keyframes the graph holds the wheel-odometry edge and, where a match was taken, the
match edge (the tracker takes a match only when it agrees with the odometry's prediction or has strong,
unambiguous scan evidence against it: :mod:`rsm_graph.tracking.decision`). A step of the optimum that the
odometry edge rejects (its χ² beyond the gate) is a jump; it is *supported* when the match edge of the
same interval accepts it. A jump with no match edge, or whose match edge rejects it too, comes from
elsewhere (loop closures pulling the chain apart, an odometry-only stretch bent by the optimiser) and is
reported: nothing measured it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import se2
from ..graph import PoseGraph
from .graph import whitened_chi2


@dataclass(frozen=True)
class UnsupportedJump:
    i: int                # keyframe before the jump
    j: int                # keyframe after it (i + 1)
    odometry_chi2: float  # χ² of the odometry edge at the optimum
    match_chi2: float | None  # χ² of the match edge, None without one
    translation_m: float  # |optimised − odometry| translation of i_T_j
    rotation_deg: float


def unsupported_jumps(graph: PoseGraph, keys, poses, threshold: float) -> list[UnsupportedJump]:
    """Keyframe intervals whose optimised step (``poses`` rows in ``keys`` order) exceeds ``threshold`` (a χ²
    gate) on the odometry edge and has no match edge within it."""
    index = {k: n for n, k in enumerate(keys)}
    by_interval: dict[tuple[int, int], dict] = {}
    for e in graph.edges:
        if e.kind in ("match", "odometry") and e.j == e.i + 1 and e.i in index and e.j in index:
            by_interval.setdefault((e.i, e.j), {})[e.kind] = e
    out = []
    for (i, j), edges in sorted(by_interval.items()):
        odo = edges.get("odometry")
        if odo is None:
            continue
        pi, pj = poses[index[i]], poses[index[j]]
        c_odo = whitened_chi2(odo, pi, pj)
        if c_odo <= threshold:
            continue
        match = edges.get("match")
        c_match = None if match is None else whitened_chi2(match, pi, pj)
        if c_match is not None and c_match <= threshold:
            continue
        d = se2.between(odo.measurement, se2.between(pi, pj))
        out.append(UnsupportedJump(i, j, round(c_odo, 1), None if c_match is None else round(c_match, 1),
                                   float(np.hypot(d[0], d[1])), float(np.degrees(abs(se2.wrap_angle(d[2]))))))
    return out
