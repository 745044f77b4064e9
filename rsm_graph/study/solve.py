"""Optimise a 2D pose graph with a robust kernel on its loop closures, in GTSAM.

Odometry edges (|i − j| = 1) keep their plain Gaussian noise: the outlier protocols never corrupt them and
the robust kernels and GNC treat them as known inliers. Loop closures get ``noiseModel.Robust`` with the
chosen mEstimator, all built through :mod:`rsm_graph.backend.noise` (shared with the SLAM pipeline).
The first pose is anchored by a prior at its initial value. The methods and their names are defined in
:mod:`rsm_graph.study.methods` (re-exported here); the support screen is :func:`rsm_graph.study.groups.supported`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import chi2, se2
from ..backend import noise
from ..backend.graph import values_to_array
from .groups import supported  # imports scipy here, so its one-off cost is not timed in solve()
from .methods import ALIASES, GNC_LOSSES, Method, parse_method  # noqa: F401  (re-exported: the method names)

# χ²(3) quantiles (rsm_graph.chi2): 99 % is the GNC inlier threshold
CHI2_3DOF_99 = chi2.quantile(0.99)
CHI2_3DOF_MEDIAN = chi2.quantile(0.5)
CHI2_3DOF_999 = chi2.quantile(0.999)


ACCEPTANCE_RULE = (
    "a loop closure is accepted when its final weight is >= 0.5: the kernel's weight w(r) at its whitened "
    "residual r for M-estimators (so L2 accepts everything), the GNC weight for GNC, and membership of the "
    "final least-squares set for the screened and verified methods")


@dataclass(frozen=True)
class Solution:
    ids: list               # vertex ids, sorted
    poses: np.ndarray       # (N, 3) optimised poses in ids order
    iterations: int         # LM iterations (summed over stages / GNC inner solves)
    seconds: float
    lc_index: np.ndarray    # indices into graph.edges of the loop closures
    lc_residual2: np.ndarray  # squared whitened residual of each loop closure at the solution
    lc_weight: np.ndarray   # final weight in [0, 1] of each loop closure (kernel weight, or GNC weight)
    lc_accepted: np.ndarray  # bool: the method's verdict on each loop closure (see ACCEPTANCE_RULE)


def whitened_residual2(graph, ids, poses, edge_index) -> np.ndarray:
    """Squared Mahalanobis norm eᵀ I e of e = Log(z⁻¹ ∘ (T_i⁻¹ T_j)) for the given edges (GTSAM's error)."""
    ij, z, info = graph.arrays()
    ij, z, info = ij[edge_index], z[edge_index], info[edge_index]
    pos = np.searchsorted(np.asarray(ids), ij)
    return chi2.mahalanobis2_information(z, se2.between(poses[pos[:, 0]], poses[pos[:, 1]]), info)


class FactorBank:
    """Everything GTSAM needs per edge, built once and reused by every stage and method on one graph.

    Graphs repeat a handful of information matrices, so each noise model is built once per (matrix, kernel).
    """

    def __init__(self, graph):
        self.graph = graph
        self.odometry = graph.odometry_mask()
        self._measured = [se2.to_pose2(e.measurement) for e in graph.edges]
        self._models: dict = {}

    def _model(self, info: np.ndarray, kernel: str, constant):
        key = (info.tobytes(), kernel, constant)
        m = self._models.get(key)
        if m is None:
            m = noise.robust(noise.from_information(info), kernel, constant)
            self._models[key] = m
        return m

    def factor_graph(self, anchor_id: int, anchor_pose, kernel: str = "none", constant=None, subset=None):
        """(NonlinearFactorGraph, loop-closure factor indices); factor 0 is a prior fixing the anchor."""
        import gtsam

        fg = gtsam.NonlinearFactorGraph()
        fg.add(gtsam.PriorFactorPose2(anchor_id, se2.to_pose2(anchor_pose),
                                      gtsam.noiseModel.Isotropic.Sigma(3, 1e-6)))
        lc_factors = []
        edges = self.graph.edges
        for k in (range(len(edges)) if subset is None else subset):
            e = edges[k]
            odo = self.odometry[k]
            if not odo:
                lc_factors.append(fg.size())
            model = self._model(e.information, "none" if odo else kernel, None if odo else constant)
            fg.add(gtsam.BetweenFactorPose2(e.i, e.j, self._measured[k], model))
        return fg, np.array(lc_factors, dtype=int)


def to_values(ids, poses):
    import gtsam

    values = gtsam.Values()
    for k, p in zip(ids, poses):
        values.insert(int(k), gtsam.Pose2(float(p[0]), float(p[1]), float(p[2])))
    return values


def lm_params(max_iterations: int = 100, rel_tol: float = 1e-5, abs_tol: float = 1e-5):
    import gtsam

    p = gtsam.LevenbergMarquardtParams()
    p.setMaxIterations(max_iterations)
    p.setRelativeErrorTol(rel_tol)
    p.setAbsoluteErrorTol(abs_tol)
    return p


@dataclass(frozen=True)
class ScreenConfig:
    support_radius: int = 10        # LCs whose endpoints both lie within this many poses support each other
    loose_gate: float = 44.6        # χ²(3) at 1 − 1e-9: drops only the wildly inconsistent edges
    fence_k: float = 5.0            # outlier fence on residual norms: median + k·1.4826·MAD
    max_rounds: int = 6             # L2 re-gating rounds until the accepted set is stable
    leverage_band: float = 10.0     # excluded edges within this × the gate are re-tested inside the fit
    stage_iterations: int = 30      # LM iterations of the robust stage
    stage_tol: float = 1e-3         # its relative/absolute error tolerance


def _lm(fg, values, params):
    import gtsam

    opt = gtsam.LevenbergMarquardtOptimizer(fg, values, params)
    result = opt.optimize()
    return result, int(opt.iterations())


def _gnc(fg, values, loss: str, known_inliers, threshold: float | None, base_params):
    import gtsam

    p = gtsam.GncLMParams(base_params)
    p.setLossType(gtsam.GncLossType.TLS if loss == "TLS" else gtsam.GncLossType.GM)
    p.setKnownInliers([int(k) for k in known_inliers])
    opt = gtsam.GncLMOptimizer(fg, values, p)
    # GTSAM compares the factor error ½ rᵀr with the threshold, so χ² quantiles are halved.
    opt.setInlierCostThresholds(0.5 * (CHI2_3DOF_99 if threshold is None else threshold))
    result = opt.optimize()
    return result, np.asarray(opt.getWeights(), dtype=float)


def _kernel_weight(kernel: str, constant, r2: np.ndarray) -> np.ndarray:
    est = noise.mestimator(kernel, constant)
    if est is None:
        return np.ones_like(r2)
    return np.array([est.weight(float(np.sqrt(v))) for v in r2])


def solve(graph, method: Method, initial=None, lm=None, screen: ScreenConfig = ScreenConfig(),
          bank: FactorBank | None = None) -> Solution:
    """Optimise ``graph`` with ``method``; ``initial`` = (ids, poses) or the odometry spanning tree.

    ``bank`` lets several methods on the same graph share the per-edge GTSAM objects (its build time is
    then not charged to any of them; pass None to include it).
    """
    from .init import spanning_tree_poses

    t0 = time.perf_counter()
    lm = lm or lm_params()
    ids, p0 = initial if initial is not None else spanning_tree_poses(graph)
    if method.verified:  # it builds its own (folded) graphs
        bank, values = None, None
    else:
        bank = bank or FactorBank(graph)
        values = to_values(ids, p0)
    lc_index = np.nonzero(~(graph.odometry_mask() if bank is None else bank.odometry))[0]
    odo_index = None if bank is None else np.nonzero(bank.odometry)[0]
    if method.verified:
        from .verify import verified_solve

        v = verified_solve(graph, ids, p0, lc_index, screen=screen)
        poses, accepted, iterations = v.poses, v.accepted, v.iterations
    elif method.screened:
        poses, iterations, accepted = _screened(bank, method, ids, p0, values, lc_index, odo_index, lm, screen)
    elif method.gnc:
        fg, lc_factors = bank.factor_graph(ids[0], p0[0])
        known = np.setdiff1d(np.arange(fg.size()), lc_factors)
        threshold = method.constant
        if method.auto_threshold:
            from .verify import auto_inlier_threshold

            threshold = auto_inlier_threshold(graph, ids, p0, lc_index)
        result, w = _gnc(fg, values, method.gnc, known, threshold, lm)
        poses = values_to_array(result)
        weight = w[lc_factors]
        iterations = -1  # GncLMOptimizer does not expose its iteration count
    else:
        fg, _ = bank.factor_graph(ids[0], p0[0], method.kernel, method.constant)
        result, iterations = _lm(fg, values, lm)
        poses = values_to_array(result)
    r2 = whitened_residual2(graph, ids, poses, lc_index)
    if method.screened or method.verified:
        weight = accepted.astype(float)
    elif not method.gnc:
        weight = _kernel_weight(method.kernel, method.constant, r2)
    return Solution(ids=list(ids), poses=poses, iterations=int(iterations), seconds=time.perf_counter() - t0,
                    lc_index=lc_index, lc_residual2=r2, lc_weight=weight, lc_accepted=weight >= 0.5)


def _stage(bank, ids, anchor, values, subset, kernel, constant, params):
    fg, _ = bank.factor_graph(ids[0], anchor, kernel, constant, subset=subset)
    result, it = _lm(fg, values, params)
    return result, values_to_array(result), it


def _screened(bank, method, ids, p0, values, lc_index, odo_index, lm, cfg: ScreenConfig):
    """Our method, in four steps (each on a sparse graph, which is what makes it fast):

    1. support screen: only loop closures with a neighbour (see :func:`supported`) enter a first robust
       solve — isolated random edges, which add fill-in and pull hardest, are left out;
    2. loose gate: every loop closure is checked against that estimate (r² ≤ ``loose_gate`` × scale);
    3. a robust solve (same kernel) on odometry + the loose-gated set, warm-started;
    4. strict gate relative to the robust scale of the residuals (r² ≤ ``gate`` × scale), then plain L2
       on the accepted set, re-gated until the set is stable — so with no outlier left the answer is the
       outlier-free least-squares optimum, not a kernel-biased one.
    """
    graph = bank.graph
    sup = supported(graph, lc_index, cfg.support_radius, (ids, p0))
    if not sup.any():  # no runs at all (a few isolated loop closures): the robust stage sees them all
        sup = np.ones(len(lc_index), dtype=bool)
    kernel = method.kernel if method.kernel != "none" else "geman_mcclure"
    constant = None if method.gnc else method.constant  # for GNC, the constant is its inlier threshold
    stage = lm_params(cfg.stage_iterations, cfg.stage_tol, cfg.stage_tol)
    anchor = p0[0]
    subset = np.sort(np.concatenate([odo_index, lc_index[sup]]))
    start = values
    if method.gnc:
        # GNC on the screened graph: sparse and with few outliers left, it is fast and reliable
        fg, lc_factors = bank.factor_graph(ids[0], anchor, subset=subset)
        known = np.setdiff1d(np.arange(fg.size()), lc_factors)
        values, _ = _gnc(fg, start, method.gnc, known, method.constant, lm)
        poses, iterations = values_to_array(values), 0
    else:
        values, poses, iterations = _stage(bank, ids, anchor, start, subset, kernel, constant, stage)
    r2 = whitened_residual2(graph, ids, poses, lc_index[sup])
    if not method.gnc and len(r2) and np.mean(r2 <= CHI2_3DOF_999) < 0.5:
        # The kernel stayed in the dead-reckoning basin (large drift: every loop closure looks like an
        # outlier from there). Restart it from least squares on the supported loop closures.
        values, _, it = _stage(bank, ids, anchor, start, subset, "none", None, stage)
        values, poses, it2 = _stage(bank, ids, anchor, values, subset, kernel, constant, stage)
        iterations += it + it2
    r2 = whitened_residual2(graph, ids, poses, lc_index)
    loose = r2 <= cfg.loose_gate * max(1.0, residual_scale(r2[sup]))
    subset = np.sort(np.concatenate([odo_index, lc_index[loose]]))
    values, poses, it = _stage(bank, ids, anchor, values, subset, kernel, constant, stage)
    iterations += it
    r2 = whitened_residual2(graph, ids, poses, lc_index)
    gate = robust_fence2(r2[loose], cfg.fence_k)
    accepted = r2 <= gate
    tried = accepted.copy()
    for _ in range(cfg.max_rounds):
        subset = np.sort(np.concatenate([odo_index, lc_index[accepted]]))
        values, poses, it = _stage(bank, ids, anchor, values, subset, "none", None, lm)
        iterations += it
        r2 = whitened_residual2(graph, ids, poses, lc_index)
        gate = robust_fence2(r2[accepted], cfg.fence_k)
        # An excluded edge is not fitted, so its residual is inflated relative to the included ones
        # (by up to 1/(1-h)² for leverage h): near misses are judged again *inside* the fit.
        accepted, tried, settled = regate(accepted, tried, r2, gate, cfg.leverage_band)
        if settled:
            break
    return poses, iterations, accepted


def regate(accepted, tried, r2, gate: float, band: float):
    """One round of the χ² gate on loop-closure residuals ``r2``: accepted edges beyond ``gate`` drop out,
    untried ones within ``band`` × gate come in (an excluded edge is not fitted, so its residual is inflated
    relative to the included ones). Returns (accepted, tried, settled: nothing changed)."""
    candidates = ~tried & (r2 <= band * gate)
    drop = accepted & (r2 > gate)
    if not candidates.any() and not drop.any():
        return accepted, tried, True
    return (accepted & ~drop) | candidates, tried | candidates, False


def robust_fence2(r2: np.ndarray, k: float = 5.0) -> float:
    """Squared outlier fence median + k·1.4826·MAD of the residual norms √r² (breakdown point 50 %).

    Distribution-free and indifferent to how far the stated information is off: M3500 states a
    conservative information (its inliers have r² ≤ 0.2, not ≈ 3), CSAIL's scan-matching loop closures
    have a heavier tail than χ²(3). For Gaussian inliers with the right information the fence is
    r² ≈ 24.5, i.e. χ²(3) at 99.998 %.
    """
    if not len(r2):
        return CHI2_3DOF_99
    r = np.sqrt(r2)
    med = np.median(r)
    return float((med + k * 1.4826 * np.median(np.abs(r - med))) ** 2)


def residual_scale(r2: np.ndarray) -> float:
    """How far the stated information is off: median r² / median of χ²(3) (breakdown point 50 %)."""
    if not len(r2):
        return 1.0
    return float(np.median(r2) / CHI2_3DOF_MEDIAN)
