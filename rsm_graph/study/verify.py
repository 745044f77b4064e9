"""Our method for graphs with real wrong loop closures: fold, robust stage, χ² gates, group check.

1. Fold the odometry chains (:mod:`rsm_graph.study.reduce`): every solve below runs on the key vertices
   only, which is what makes the method fast on long trajectories with few loop closures.
2. Robust stage: Cauchy on all loop closures, from dead reckoning.
3. Gate: a loop closure is kept when r² ≤ χ²₃(99 %) · s, with s = min(1, median r² / median χ²₃) over
   the loop closures the robust stage trusts. The stated information is the noise model: if the
   residuals show it is conservative (s < 1, as in M3500) the gate tightens with it; residuals heavier
   than stated are what wrong loop closures look like, so the gate never widens beyond the stated model.
4. Least squares on odometry + kept loop closures, re-gated until the set is stable (near misses are
   re-tested inside the fit), so with no outlier left the answer is the least-squares optimum.
5. Group check (optional, ``check_rounds`` > 0; off by default — on the benchmark graphs it cost more
   time than it gained): loop closures that agree over short odometry segments form groups
   (:mod:`rsm_graph.study.groups`); a whole group is dropped when removing it lowers the total χ² of the
   graph by more than χ²_{3k}(99 %) · s (k = its size): a group of wrong but mutually consistent loop
   closures is paid for by bending the odometry, which a per-edge residual does not show.
6. Choice: the screened method (support pre-screen, robust stage, relative fence; exact on the
   Sünderhauf–Protzel protocols, where a robust stage from dead reckoning can fall into a wrong basin)
   runs too, and of the three solutions (screened, steps 2 and 4) the answer is the one whose accepted
   set is most self-consistent: the lowest total χ² of odometry + accepted loop closures over its
   expectation s · 3m (:func:`normalised_chi2`). A set that bends the odometry to fit wrong loop
   closures pays for it in the odometry's χ²; a wrong basin pays in the loop closures'.

Per-edge gates are family-wise: with L loop closures a 1 − α/L quantile wrongly rejects α = 1 % of an
inlier in expectation, so the rule is the same for 200 loop closures as for 3000.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import chi2
from .groups import loop_closure_groups
from .reduce import reduce_graph

P_GATE = 0.99


chi2_isf = chi2.upper_quantile
CHI2_3_MEDIAN = chi2.quantile(0.5)


@dataclass(frozen=True)
class VerifyConfig:
    kernel: str = "cauchy"      # robust stage
    group_radius: int = 10      # loop closures within this many poses at both ends may share a group
    group_gate: float = 16.26623619623813  # χ²₃(99.9 %) on the small cycle of two loop closures
    max_rounds: int = 8
    leverage_band: float = 10.0  # excluded edges within this × the gate are re-tested inside the fit
    check_iterations: int = 30   # LM budget of the robust stage and of each leave-one-group-out solve
    check_tol: float = 1e-3
    check_groups: int = 8        # groups tested per round: those with the largest χ² per degree of freedom
    check_rounds: int = 0        # rounds of the group check (one group dropped per round); off by default


@dataclass(frozen=True)
class Verified:
    poses: np.ndarray        # (N, 3) in ids order
    accepted: np.ndarray     # (L,) bool over the loop closures (graph order)
    iterations: int
    scale: float             # s of the gates
    groups: np.ndarray       # (L,) group label of each loop closure (its own index without a group check)
    groups_dropped: int
    robust_poses: np.ndarray     # the robust stage's solution (step 2) …
    robust_accepted: np.ndarray  # … and the loop closures it trusts (kernel weight ≥ 0.5)


def _lm(fg, values, max_iterations=100, tol=1e-5):
    import gtsam

    from .solve import lm_params

    opt = gtsam.LevenbergMarquardtOptimizer(fg, values, lm_params(max_iterations, tol, tol))
    return opt.optimize(), int(opt.iterations())


def verified_solve(graph, ids, p0, lc_index, cfg: VerifyConfig = VerifyConfig()) -> Verified:
    from .solve import to_values, values_to_array

    R = reduce_graph(graph, (ids, p0))
    lcr = np.nonzero(~R.inlier)[0]                       # reduced-edge positions of the loop closures
    order = np.searchsorted(lc_index, R.edge_index[lcr])  # … and their positions in lc_index
    lcr = lcr[np.argsort(order)]                          # now lcr[k] is loop closure lc_index[k]
    inl = np.nonzero(R.inlier)[0]
    L = len(lc_index)
    iterations = 0

    def solve(mask, kernel="none", start=None, quick=False):
        nonlocal iterations
        fg = R.factor_graph(lcr[mask], kernel)
        res, it = _lm(fg, to_values(R.key_ids, R.dead[R.key] if start is None else start),
                      *((cfg.check_iterations, cfg.check_tol) if quick else ()))
        iterations += it
        return values_to_array(res)

    def total(kp, mask):
        return float(R.residual2(kp, np.concatenate([inl, lcr[mask]])).sum())

    if L == 0:
        return Verified(p0, np.zeros(0, bool), 0, 1.0, np.zeros(0, int), 0, p0, np.zeros(0, bool))
    kp = solve(np.ones(L, bool), cfg.kernel, quick=True)
    r2 = R.residual2(kp, lcr)
    from ..backend import noise

    c = noise.KERNEL_DEFAULTS[cfg.kernel]
    trusted = r2 <= c * c  # Cauchy weight ≥ 0.5
    s = min(1.0, float(np.median(r2[trusted]) / CHI2_3_MEDIAN)) if trusted.any() else 1.0
    # family-wise: with L tests, a 1 − α/L quantile wrongly rejects α inliers in expectation (α = 1 − P_GATE)
    gate = chi2_isf((1 - P_GATE) / L, 3) * s
    accepted = r2 <= gate
    robust_poses, robust_accepted = R.expand(kp), trusted
    tried = accepted.copy()
    for _ in range(cfg.max_rounds):
        kp = solve(accepted, start=kp)
        r2 = R.residual2(kp, lcr)
        candidates = ~tried & (r2 <= cfg.leverage_band * gate)
        drop = accepted & (r2 > gate)
        if not candidates.any() and not drop.any():
            break
        tried |= candidates
        accepted = (accepted & ~drop) | candidates
    labels = (loop_closure_groups(graph, lc_index, cfg.group_radius, (ids, p0), cfg.group_gate)
              if cfg.check_rounds > 0 else np.arange(L))
    dropped = 0
    n_groups = max(1, len(np.unique(labels[accepted])))
    F = total(kp, accepted)
    for _ in range(cfg.check_rounds):
        if not accepted.any():
            break
        worst, worst_excess, worst_kp = None, 0.0, None
        r2 = R.residual2(kp, lcr)
        live = np.unique(labels[accepted])
        per_dof = np.array([r2[accepted & (labels == gl)].mean() for gl in live])
        for gl in live[np.argsort(-per_dof)][:cfg.check_groups]:
            members = accepted & (labels == gl)
            without = accepted & ~members
            k2 = solve(without, start=kp, quick=True)
            excess = (F - total(k2, without)) / (chi2_isf((1 - P_GATE) / n_groups, 3 * members.sum()) * s)
            if excess > 1.0 and excess > worst_excess:
                worst, worst_excess, worst_kp = gl, excess, k2
        if worst is None:
            break
        accepted &= labels != worst
        kp = solve(accepted, start=worst_kp)
        F = total(kp, accepted)
        dropped += 1
    return Verified(R.expand(kp), accepted, iterations, s, labels, dropped, robust_poses, robust_accepted)


def normalised_chi2(graph, ids, poses, accepted, lc_index) -> float:
    """Total χ² of odometry + accepted loop closures over its χ² expectation s · 3m (m accepted, s their
    scale capped at 1, as for the gates): ≈ 1 for a self-consistent set, ≫ 1 for a set that bends the
    odometry to fit wrong loop closures."""
    from .solve import whitened_residual2

    m = int(accepted.sum())
    if m == 0:
        return np.inf
    odo = np.nonzero(graph.odometry_mask())[0]
    r_lc = whitened_residual2(graph, ids, poses, lc_index[accepted])
    total = float(r_lc.sum() + whitened_residual2(graph, ids, poses, odo).sum())
    s = min(1.0, float(np.median(r_lc) / CHI2_3_MEDIAN))
    return total / (3 * m * max(s, 1e-12))


def auto_inlier_threshold(graph, ids, p0, lc_index, kernel: str = "cauchy") -> float:
    """GNC inlier threshold on r² from the graph's own residuals: χ²₃(1 − α/L) · s, with s the scale of
    the loop closures a robust pilot (Cauchy on the folded graph) trusts, capped at 1 as for the gates."""
    from ..backend import noise
    from .solve import to_values, values_to_array

    L = len(lc_index)
    if L == 0:
        return chi2_isf(1 - P_GATE, 3)
    R = reduce_graph(graph, (ids, p0))
    lcr = np.nonzero(~R.inlier)[0]
    res, _ = _lm(R.factor_graph(lcr, kernel), to_values(R.key_ids, R.dead[R.key]), 30, 1e-3)
    r2 = R.residual2(values_to_array(res), lcr)
    c = noise.KERNEL_DEFAULTS[kernel]
    trusted = r2 <= c * c
    s = min(1.0, float(np.median(r2[trusted]) / CHI2_3_MEDIAN)) if trusted.any() else 1.0
    return chi2_isf((1 - P_GATE) / L, 3) * s
