"""Optimise a 2D pose graph with a robust kernel on its loop closures, in GTSAM.

Odometry edges (|i − j| = 1) keep their plain Gaussian noise: the outlier protocols never corrupt them and
the robust kernels and GNC treat them as known inliers. Loop closures get ``noiseModel.Robust`` with the
chosen mEstimator, all built through :mod:`rsm_graph.backend.noise` (shared with the SLAM pipeline).
The first pose is anchored by a prior at its initial value.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree  # imported here so that its one-off import cost is not timed in solve()

from .. import chi2, se2
from ..errors import UsageError
from ..backend import noise
from ..backend.graph import values_to_array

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


# ----------------------------------------------------------------------------------------------------
# Methods

GNC_LOSSES = {"gnc-tls": "TLS", "gnc-gm": "GM"}
ALIASES = {"l2": "none", "gm": "geman_mcclure", "geman-mcclure": "geman_mcclure"}


@dataclass(frozen=True)
class Method:
    """One way of optimising a graph with outliers. ``label`` is what tables and JSON call it."""
    label: str
    kernel: str = "none"          # mEstimator on loop closures (noise.KERNELS)
    constant: float | None = None  # kernel constant in whitened units (None: noise.KERNEL_DEFAULTS)
    gnc: str | None = None        # "TLS" | "GM": GncLMOptimizer, odometry + prior as known inliers
    screened: bool = False        # support pre-screen → robust stage → gated L2 refinement
    verified: bool = False        # our method: folded chains, χ² gates, group check (study.verify)
    auto_threshold: bool = False  # GNC: inlier threshold from the graph's own residuals (gnc-tls-auto)


def parse_method(text: str) -> Method:
    """``dcs``, ``dcs:2.5``, ``gnc-tls``, ``gnc-gm``, ``screened`` (GM stage), ``screened-dcs``,
    ``screened-gnc-tls`` (GNC-TLS as the first robust stage), …"""
    name, _, const = text.strip().lower().partition(":")
    if name in ("gnc-tls-auto", "gnc-gm-auto"):
        if const:
            raise ValueError(f"method {text!r}: the automatic threshold takes no constant")
        return Method(text.strip(), gnc=GNC_LOSSES[name[:-5]], auto_threshold=True)
    if name == "verified":
        if const:
            raise ValueError(f"method {text!r}: 'verified' takes no constant")
        return Method(text.strip(), kernel="cauchy", verified=True)
    constant = None
    if const:
        try:
            constant = float(const)
        except ValueError:
            raise UsageError(f"method {text!r}: kernel constant {const!r} is not a number") from None
        if not constant > 0:
            raise UsageError(f"method {text!r}: kernel constant must be > 0")
    screened = name.startswith("screened")
    base = name[len("screened"):].lstrip("-") if screened else name
    if screened and not base:
        base = "geman_mcclure"
    base = ALIASES.get(base, base)
    if base in GNC_LOSSES:
        # screened-gnc-*: GNC is the first robust stage, Geman-McClure the second
        return Method(text.strip(), kernel="geman_mcclure" if screened else "none", gnc=GNC_LOSSES[base],
                      constant=constant, screened=screened)
    if base not in noise.KERNELS:
        valid = ", ".join(sorted(set(noise.KERNELS) | set(ALIASES) | set(GNC_LOSSES)))
        raise UsageError(f"unknown method {text!r}; valid: {valid}, and screened[-KERNEL] (our method)")
    return Method(text.strip(), kernel=base, constant=constant, screened=screened)


@dataclass(frozen=True)
class ScreenConfig:
    support_radius: int = 10        # LCs whose endpoints both lie within this many poses support each other
    loose_gate: float = 44.6        # χ²(3) at 1 − 1e-9: drops only the wildly inconsistent edges
    fence_k: float = 5.0            # outlier fence on residual norms: median + k·1.4826·MAD
    max_rounds: int = 6             # L2 re-gating rounds until the accepted set is stable
    leverage_band: float = 10.0     # excluded edges within this × the gate are re-tested inside the fit
    stage_iterations: int = 30      # LM iterations of the robust stage
    stage_tol: float = 1e-3         # its relative/absolute error tolerance


def _adjoint(T: np.ndarray) -> np.ndarray:
    """SE(2) adjoint (N,3,3) in GTSAM's (x, y, θ) order: Exp(Ad(T) ξ) = T Exp(ξ) T⁻¹."""
    c, s_, x, y = np.cos(T[:, 2]), np.sin(T[:, 2]), T[:, 0], T[:, 1]
    A = np.zeros((len(T), 3, 3))
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2] = c, -s_, y
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 2] = s_, c, -x
    A[:, 2, 2] = 1.0
    return A


def _transport(T: np.ndarray, cov: np.ndarray) -> np.ndarray:
    A = _adjoint(T)
    return A @ cov @ np.transpose(A, (0, 2, 1))


def supported(graph, lc_index, radius: int, dead_reckoning, gate: float = CHI2_3DOF_999) -> np.ndarray:
    """Loop closures confirmed by a *consistent* neighbour: another loop closure within ``radius`` poses at
    both ends (real ones come in runs along a revisited stretch, forwards (i+m, j+m) or backwards
    (i+m, j−m)) such that the small cycle z_a⁻¹ ∘ O(lo_a→lo_b) ∘ z_b ∘ O(hi_b→hi_a) through the two short
    odometry segments O is the identity within ``gate`` (χ², covariance propagated to first order).

    The test involves only short odometry segments, so it works however far the dead reckoning has
    drifted. A random wrong edge almost never has such a partner; mutually consistent groups do and are
    left to the robust stage. ``dead_reckoning`` = (ids, poses) composed along the odometry.
    """
    ij, z, info = graph.arrays()
    ij, z, info = ij[lc_index], z[lc_index], info[lc_index]
    out = np.zeros(len(lc_index), dtype=bool)
    if len(lc_index) < 2:
        return out
    flip = ij[:, 0] > ij[:, 1]
    lo_hi = np.sort(ij, axis=1)
    cov = np.linalg.inv(info)
    # orient every loop closure lo → hi; (z Exp ξ)⁻¹ = z⁻¹ Exp(−Ad(z) ξ)
    cov[flip] = _transport(z[flip], cov[flip])
    z = np.where(flip[:, None], se2.inverse(z), z)
    pairs = cKDTree(lo_hi.astype(float)).query_pairs(radius, p=np.inf, output_type="ndarray")
    if not len(pairs):
        return out
    ids, P = dead_reckoning
    pos = np.searchsorted(np.asarray(ids), lo_hi)
    a, b = pairs[:, 0], pairs[:, 1]
    o1 = se2.between(P[pos[a, 0]], P[pos[b, 0]])
    o2 = se2.between(P[pos[b, 1]], P[pos[a, 1]])
    odo = graph.odometry_mask()
    step_cov = np.linalg.inv(np.array([e.information for e, o in zip(graph.edges, odo) if o])).mean(axis=0) \
        if odo.any() else np.zeros((3, 3))
    n1 = np.abs(lo_hi[a, 0] - lo_hi[b, 0])[:, None, None]
    n2 = np.abs(lo_hi[a, 1] - lo_hi[b, 1])[:, None, None]
    tail_b = se2.compose(z[b], o2)                       # z_b ∘ O2
    tail_o1 = se2.compose(o1, tail_b)                    # O1 ∘ z_b ∘ O2
    loop = se2.compose(se2.inverse(z[a]), tail_o1)
    # right-perturbation of each factor, moved to the end of the product
    sigma = (_transport(se2.inverse(loop), cov[a])                   # z_a⁻¹ (sign irrelevant for Σ)
             + _transport(se2.inverse(tail_b), n1 * step_cov)        # O1
             + _transport(se2.inverse(o2), cov[b])                   # z_b
             + n2 * step_cov)                                        # O2
    e = se2.log(loop)
    r2 = np.einsum("ni,nij,nj->n", e, np.linalg.inv(sigma), e)
    ok = r2 <= gate
    out[a[ok]] = True
    out[b[ok]] = True
    return out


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
    bank = bank or FactorBank(graph)
    ids, p0 = initial if initial is not None else spanning_tree_poses(graph)
    lc_index = np.nonzero(~bank.odometry)[0]
    odo_index = np.nonzero(bank.odometry)[0]
    values = to_values(ids, p0)
    if method.verified:
        from .verify import normalised_chi2, verified_solve

        v = verified_solve(graph, ids, p0, lc_index)
        scr = _screened(bank, Method("screened", kernel="geman_mcclure", screened=True), ids, p0, values,
                        lc_index, odo_index, lm, screen)
        candidates = [(scr[0], scr[2]), (v.poses, v.accepted), (v.robust_poses, v.robust_accepted)]
        score = [normalised_chi2(graph, ids, c[0], c[1], lc_index) for c in candidates]
        poses, accepted = candidates[int(np.argmin(score))]
        iterations = scr[1] + v.iterations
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
        candidates = ~tried & (r2 <= cfg.leverage_band * gate)
        drop = accepted & (r2 > gate)
        if not candidates.any() and not drop.any():
            break
        tried |= candidates
        accepted = (accepted & ~drop) | candidates
    return poses, iterations, accepted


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
