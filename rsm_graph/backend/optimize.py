"""Optimiser wrappers: batch Levenberg–Marquardt (default), iSAM2 and GNC (TLS / GM).

All three take the same :class:`~rsm_graph.backend.graph.PoseGraph` and return an
:class:`OptimizeResult`. GTSAM's ``IndeterminantLinearSystemException`` (an under-constrained graph)
surfaces as :class:`BackendError`, a user-facing error; the pipeline can instead fall back to its
initial (front-end) estimate and record that in the report.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ..errors import RsmError
from ..graph import PoseGraph
from .graph import to_gtsam, values_to_array
from .noise import KERNEL_DEFAULTS

OPTIMIZERS = ("lm", "isam2", "gnc_tls", "gnc_gm")


class BackendError(RsmError):
    """The graph could not be solved (under-constrained / indeterminant linear system)."""


@dataclass(frozen=True)
class BackendConfig:
    optimizer: Literal["lm", "isam2", "gnc_tls", "gnc_gm"] = field(default="lm", metadata=dict(
        help="lm: batch Levenberg-Marquardt; isam2: incremental; gnc_tls / gnc_gm: graduated "
             "non-convexity with odometry and scan-match edges as known inliers"))
    kernel: Literal["none", "huber", "cauchy", "tukey", "geman_mcclure", "welsch", "dcs"] = field(
        default="geman_mcclure", metadata=dict(help="robust kernel on the robust_edges kinds (lm, isam2)"))
    kernel_constant: float | None = field(default=None, metadata=dict(
        help="kernel constant in whitened units (null: the kernel's 95%-efficiency default)"))
    robust_edges: tuple[Literal["match", "odometry", "loop"], ...] = field(
        default=("match", "odometry", "loop"), metadata=dict(
            help="edge kinds that get the kernel (wheel odometry has gross errors too: slip, frozen encoders)"))
    graduated: bool = field(default=True, metadata=dict(
        help="lm / isam2: solve first with the kernel constant x100, then x10, then as configured, each from "
             "the previous solution. A loop closure after long drift starts hundreds of sigmas away, where "
             "the kernel gives it ~zero weight and LM stalls; a wide kernel first moves the graph into the "
             "basin while still bounding the pull of a wrong edge (graduated non-convexity in 3 steps)"))
    max_iterations: int = field(default=100, metadata=dict(min=1, help="optimiser iteration limit"))
    relative_error_tol: float = field(default=1e-6, metadata=dict(
        positive=True, help="stop when the relative cost decrease is below this"))
    absolute_error_tol: float = field(default=0.01, metadata=dict(
        positive=True, help="... or when an iteration lowers the cost (the graph's negative log-likelihood, "
                            "nats) by less than this: a likelihood ratio of 1.01 is no evidence either way. A "
                            "relative tolerance alone lets the slow crawl of redescending kernels near their "
                            "optimum run longer the more loop closures a graph has"))
    fallback_to_initial: bool = field(default=True, metadata=dict(
        help="if GTSAM finds the system indeterminant, keep the front-end estimate (recorded in report.json) "
             "instead of failing"))


@dataclass(frozen=True)
class OptimizeResult:
    keys: tuple[int, ...]
    poses: np.ndarray  # (len(keys), 3)
    optimizer: str
    iterations: int
    initial_error: float
    final_error: float
    seconds: float
    factor_weights: np.ndarray | None = None  # GNC weights per factor (1 inlier … 0 outlier)
    edge_weights: np.ndarray | None = None  # the same per graph edge, in graph.edges order


def _is_indeterminant(exc: Exception) -> bool:
    return "ndetermina" in str(exc)


def optimize(graph: PoseGraph, config: BackendConfig, initial: np.ndarray | None = None) -> OptimizeResult:
    """Solve the graph with the configured optimiser; raises BackendError if it is indeterminant.

    ``initial`` (len(nodes), 3) in sorted key order replaces the nodes' poses as the starting point.
    """
    import gtsam

    t0 = time.perf_counter()
    gnc = config.optimizer.startswith("gnc")
    fg, values, kinds = to_gtsam(graph, "none" if gnc else config.kernel, config.kernel_constant,
                                       tuple(config.robust_edges))
    keys = tuple(sorted(graph.nodes))
    if initial is not None:
        for k, p in zip(keys, np.asarray(initial, dtype=float)):
            values.update(k, gtsam.Pose2(*p))
    initial_error = fg.error(values)
    weights = None
    try:
        if config.graduated and not gnc and config.kernel != "none":
            c = KERNEL_DEFAULTS[config.kernel] if config.kernel_constant is None else config.kernel_constant
            for scale in (100.0, 10.0):
                fg_wide, _, _ = to_gtsam(graph, config.kernel, c * scale, tuple(config.robust_edges))
                values = _lm(fg_wide, values, config)[0]
        if config.optimizer == "lm":
            result, iterations = _lm(fg, values, config)
        elif config.optimizer == "isam2":
            result, iterations = _isam2(fg, values, kinds, graph, keys)
        else:
            params = gtsam.GncLMParams()
            params.setLossType(gtsam.GncLossType.TLS if config.optimizer == "gnc_tls" else gtsam.GncLossType.GM)
            params.setMaxIterations(config.max_iterations)
            # The prior, wheel odometry and sequential scan matches are trusted: only loop closures
            # are candidates for rejection.
            params.setKnownInliers([k for k, kind in enumerate(kinds) if kind != "loop"])
            opt = gtsam.GncLMOptimizer(fg, values, params)
            result = opt.optimize()
            weights = np.asarray(opt.getWeights(), dtype=float)
            iterations = -1  # GTSAM does not expose the GNC iteration count
    except RuntimeError as exc:
        if _is_indeterminant(exc):
            raise BackendError(
                "the pose graph is under-constrained (GTSAM: indeterminant linear system); "
                "the log may have gaps with neither odometry nor matchable scans") from None
        raise
    edge_weights = None if weights is None else weights[[k for k, kind in enumerate(kinds) if kind != "prior"]]
    return OptimizeResult(keys, values_to_array(result, keys), config.optimizer, int(iterations),
                          float(initial_error), float(fg.error(result)), time.perf_counter() - t0, weights,
                          edge_weights)


def _lm(fg, values, config: BackendConfig):
    import gtsam

    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(config.max_iterations)
    params.setRelativeErrorTol(config.relative_error_tol)
    params.setAbsoluteErrorTol(config.absolute_error_tol)
    opt = gtsam.LevenbergMarquardtOptimizer(fg, values, params)
    return opt.optimize(), opt.iterations()


def _isam2(fg, values, kinds, graph: PoseGraph, keys):
    """Feed iSAM2 node by node in key order (each factor with the newest of its keys), as online."""
    import gtsam

    newest = {}
    # factor 0 is the prior on keys[0]; the others follow graph.edges
    newest.setdefault(keys[0], []).append(0)
    for k, e in enumerate(graph.edges, start=1):
        newest.setdefault(max(e.i, e.j), []).append(k)
    isam = gtsam.ISAM2(gtsam.ISAM2Params())
    updates = 0
    for key in keys:
        batch = gtsam.NonlinearFactorGraph()
        for k in newest.get(key, []):
            batch.add(fg.at(k))
        new_values = gtsam.Values()
        new_values.insert(key, values.atPose2(key))
        isam.update(batch, new_values)
        updates += 1
    isam.update()  # one more relinearisation pass over the loop closures just added
    return isam.calculateEstimate(), updates
