"""Quality without ground truth: what a finished run says about itself.

Every figure follows from the run's own noise models, so it needs no reference trajectory:

* the residual of every edge at the optimum against its covariance, as a whitened χ² (3 dof): an edge
  model that is honest gives χ²(3) values, 5 % of them above the 95 % quantile (7.81); loop closures are
  listed one by one, sequential scan matches summarised;
* the share of keyframe steps whose scan match was dropped, so that only odometry links the two keyframes;
* degenerate stretches: runs of keyframe steps whose match was degenerate (a corridor: the odometry fills
  in the direction the scans cannot observe), by stamp;
* the torn intervals (:mod:`.backend.consistency`), by stamp;
* the size of the keyframes' marginal covariances (:mod:`.backend.marginals`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import chi2

#: the probability of the per-edge gate the residuals are counted against
GATE_PROBABILITY = 0.95


@dataclass(frozen=True)
class EdgeResidual:
    """A loop closure's residual at the optimum: whitened χ² (3 dof) of Log(z⁻¹ ∘ T_i⁻¹ T_j) against the
    edge's covariance, its leverage and the standardised χ² against the residual's own covariance
    (:meth:`.backend.marginals.GraphMarginals.residual`)."""
    keyframes: tuple  # (old, new)
    stamps: tuple
    chi2: float
    leverage: float | None = None
    standardized_chi2: float | None = None


@dataclass(frozen=True)
class ResidualSummary:
    """χ² (3 dof) of one kind of edge at the optimum: against the edge's covariance (smaller than χ²(3) by
    the leverage, on average 3 − leverage) and standardised (χ²(3) for honest covariances: median 2.37,
    mean 3, 5 % above the gate)."""
    edges: int
    over_gate: int  # χ² above the GATE_PROBABILITY quantile
    median_chi2: float | None
    mean_chi2: float | None
    mean_leverage: float | None = None
    standardized_edges: int = 0  # edges with a standardised χ² (not dangling)
    standardized_over_gate: int = 0
    standardized_median_chi2: float | None = None
    standardized_mean_chi2: float | None = None

    @classmethod
    def of(cls, values, leverage=(), standardized=()) -> "ResidualSummary":
        v = np.asarray(values, dtype=float)
        s = np.asarray([x for x in standardized if x is not None], dtype=float)
        gate = chi2.quantile(GATE_PROBABILITY)
        return cls(len(v), int(np.count_nonzero(v > gate)), _r(np.median, v), _r(np.mean, v),
                   _r(np.mean, np.asarray(leverage, dtype=float)), len(s), int(np.count_nonzero(s > gate)),
                   _r(np.median, s), _r(np.mean, s))


def _r(f, v):
    return round(float(f(v)), 4) if len(v) else None


@dataclass(frozen=True)
class Stretch:
    """Consecutive keyframe steps with a degenerate match, from keyframe ``keyframes[0]`` to ``[1]``."""
    keyframes: tuple
    stamps: tuple


@dataclass(frozen=True)
class QualityReport:
    gate_chi2: float  # the χ²(3) quantile at GATE_PROBABILITY
    loop_residuals: tuple  # of EdgeResidual, the kept loop closures
    loop_summary: ResidualSummary
    match_summary: ResidualSummary  # the sequential scan-match edges
    keyframe_steps: int
    odometry_only_steps: int  # keyframe steps without a scan-match edge
    odometry_only_share: float
    degenerate_steps: int
    degenerate_stretches: tuple  # of Stretch
    torn_stamps: tuple  # stamps of the torn intervals' later keyframes
    covariance_frame: str  # the frame of keyframes_covariance.txt
    position_sigma_m: dict | None  # {"median", "max"} of the keyframes' largest position std (None: not computed)
    heading_sigma_deg: dict | None


def quality_report(graph, poses, stamps, keyframe_actions, torn_stamps, marginals=None,
                   frame: str = "world") -> QualityReport:
    """The section of report.json for a solved run: ``graph`` the final PoseGraph, ``poses`` its optimum
    (sorted key order), ``stamps`` the keyframe stamps, ``keyframe_actions`` the edge-policy action of each
    keyframe step (keyframe 1 on), ``marginals`` the graph's :class:`~.backend.marginals.GraphMarginals` at
    ``poses`` (None: no covariances, no standardised residuals)."""
    from .backend.graph import whitened_chi2

    poses = np.asarray(poses, dtype=float)
    index = {k: n for n, k in enumerate(sorted(graph.nodes))}
    loops, matches = [], []
    for n, e in enumerate(graph.edges):
        if e.kind not in ("loop", "match"):
            continue
        c, lev, std = whitened_chi2(e, poses[index[e.i]], poses[index[e.j]]), None, None
        if marginals is not None:
            try:
                c, lev, std = marginals.residual(n + 1)  # factor 0 is the gauge prior
            except RuntimeError:  # GTSAM could not form this joint marginal: the plain χ² stands
                pass
        if e.kind == "match":
            matches.append((c, lev, std))
        else:
            loops.append(EdgeResidual((e.i, e.j), (float(stamps[index[e.i]]), float(stamps[index[e.j]])),
                                      round(float(c), 4), None if lev is None else round(lev, 4),
                                      None if std is None else round(std, 4)))
    covariances = None if marginals is None else marginals.covariances(frame)
    steps = len(poses) - 1
    with_match = {e.j for e in graph.edges if e.kind == "match" and e.j == e.i + 1}
    odo_only = steps - len(with_match)
    actions = list(keyframe_actions)
    return QualityReport(
        gate_chi2=chi2.quantile(GATE_PROBABILITY), loop_residuals=tuple(loops),
        loop_summary=_summary([(r.chi2, r.leverage, r.standardized_chi2) for r in loops]),
        match_summary=_summary(matches),
        keyframe_steps=steps, odometry_only_steps=odo_only,
        odometry_only_share=round(odo_only / steps, 4) if steps else 0.0,
        degenerate_steps=sum(a == "degenerate" for a in actions),
        degenerate_stretches=tuple(Stretch((a, b), (float(stamps[a]), float(stamps[b])))
                                   for a, b in degenerate_stretches(actions)),
        torn_stamps=tuple(float(t) for t in torn_stamps), covariance_frame=frame,
        position_sigma_m=None if covariances is None else _spread(_position_sigma(covariances)),
        heading_sigma_deg=None if covariances is None else _spread(
            np.degrees(np.sqrt(np.maximum(np.asarray(covariances)[:, 2, 2], 0.0)))))


def _summary(rows) -> ResidualSummary:
    """ResidualSummary of (χ², leverage or None, standardised χ² or None) rows."""
    return ResidualSummary.of([r[0] for r in rows], [r[1] for r in rows if r[1] is not None], [r[2] for r in rows])


def degenerate_stretches(actions) -> list[tuple[int, int]]:
    """(first, last) keyframes of each run of degenerate steps; ``actions[k]`` is the step k → k + 1."""
    out, start = [], None
    for k, a in enumerate(list(actions) + [None]):
        if a == "degenerate" and start is None:
            start = k
        elif a != "degenerate" and start is not None:
            out.append((start, k))
            start = None
    return out


def _position_sigma(covariances) -> np.ndarray:
    """The largest position std of each covariance (square root of the top eigenvalue of its xy block)."""
    xy = np.asarray(covariances, dtype=float)[:, :2, :2]
    return np.sqrt(np.maximum(np.linalg.eigvalsh(xy)[:, -1], 0.0))


def _spread(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {"median": round(float(np.median(v)), 6), "max": round(float(np.max(v)), 6)}
