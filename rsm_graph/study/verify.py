"""Our method for graphs with real wrong loop closures: fold, screen, χ² gates, choose the consistent set.

1. Fold the odometry chains (:mod:`rsm_graph.study.reduce`): every solve below runs on the key vertices
   only, which is what makes the method fast on long trajectories with few loop closures.
2. Screened candidate: the screened method (support pre-screen, Geman-McClure stage, loose gate, robust
   stage, least squares re-gated by a distribution-free fence; exact on the Sünderhauf–Protzel
   protocols, where a robust stage from dead reckoning can fall into a wrong basin), on the folded graph.
   It stands alone when the noise model confirms it: every loop closure it accepts passes the
   family-wise gate χ²₃(1 − α/L) · s at the set's own scale s (below).
3. Otherwise two robust candidates compete with it: Cauchy on all loop closures from dead reckoning
   (the loop closures it trusts, kernel weight ≥ 0.5), and that solution gated — r² ≤ χ²₃(1 − α/L) · s,
   s = min(1, median r² / median χ²₃) over the trusted loop closures — then least squares on odometry +
   kept loop closures, re-gated until the set is stable (near misses re-tested inside the fit). The
   stated information is the noise model: if the residuals show it is conservative (s < 1, as in M3500)
   the gate tightens with it; residuals heavier than stated are what wrong loop closures look like, so
   the gate never widens beyond the stated model.
4. Choice: the candidate whose accepted set is most self-consistent, the lowest total χ² of odometry +
   accepted loop closures over its expectation s · 3m (:meth:`_Folded.normalised`; of order 1 for a
   consistent set, since s comes from the loop closures' residuals and the odometry's share of the χ²
   comes on top). A set that bends the odometry to fit wrong loop closures pays for it in the odometry's
   χ²; a wrong basin pays in the loop closures'.
5. Group check (optional, ``check_rounds`` > 0; off by default — on the benchmark graphs it cost more
   time than it gained): loop closures that agree over short odometry segments form groups
   (:mod:`rsm_graph.study.groups`); a whole group is dropped when removing it lowers the total χ² of the
   graph by more than χ²_{3k}(99 %) · s (k = its size).
6. Evidence (``evidence``, on by default, when the odometry is one chain): loop closures that agree over
   short odometry segments form groups (:mod:`rsm_graph.study.groups`); the groups with a member
   accepted above are admitted or not as a whole by their Bayes factor against "the place recognition
   matched some other place" (:mod:`rsm_graph.study.evidence`: the odometry's prediction under its
   stated noise vs a uniform place in the map's extent, each group conditioned on those admitted
   before it). The χ² stages alone cannot reject a consistent wrong group on a graph whose stated
   odometry noise lets the odometry bend to fit it; the Bayes factor pays for that freedom (Occam
   factor). Accepted loop closures outside the admitted groups are dropped, and members of admitted
   groups that the χ² stages left out (the heavy tail of real residuals, which the set's scale s
   cuts off) are taken back, each only when a χ² increment test agrees (:func:`_evidence_step`); so
   are the members of groups with no accepted member at all, judged after the others and conditioned
   on them (a lone real loop closure the scale s cut off has no accepted neighbour to vouch for it).
7. Polish: the chosen candidate's own cost on the full graph (least squares on its set, or the robust
   kernel for the robust candidate, on every loop closure the evidence step did not veto), from the
   expanded folded solution, so the answer is that cost's optimum and not its first-order folded
   approximation. Step 6 changes which loop closures enter the chosen cost, never the cost itself: a
   candidate chosen for its heavy-tailed kernel keeps it.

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
    evidence: bool = True        # step 6: groups judged by their Bayes factor against aliasing (study.evidence)


@dataclass(frozen=True)
class Verified:
    poses: np.ndarray        # (N, 3) in ids order
    accepted: np.ndarray     # (L,) bool over the loop closures (graph order)
    iterations: int
    scale: float             # s of the gates
    groups: np.ndarray       # (L,) group label of each loop closure (its own index without a group check)
    groups_dropped: int
    chosen: str              # which candidate won (step 4): "screened", "robust", "regated"; "evidence": step 6
                             # changed the set; "none": no loop closure


def _lm(fg, values, max_iterations=100, tol=1e-5):
    import gtsam

    from .solve import lm_params

    opt = gtsam.LevenbergMarquardtOptimizer(fg, values, lm_params(max_iterations, tol, tol))
    return opt.optimize(), int(opt.iterations())


def verified_solve(graph, ids, p0, lc_index, cfg: VerifyConfig = VerifyConfig(), screen=None) -> Verified:
    """Steps 1–7 of the module docstring on ``graph`` from dead reckoning (ids, p0); every solve runs on
    the folded graph. ``screen``: the screened method's settings (:class:`rsm_graph.study.solve.ScreenConfig`)."""
    from .solve import ScreenConfig

    folded = _Folded(graph, ids, p0, lc_index, cfg)
    L = len(lc_index)
    if L == 0:
        return Verified(p0, np.zeros(0, bool), 0, 1.0, np.zeros(0, int), 0, "none")
    acc_s, kp_s = _screened(folded, graph, ids, p0, lc_index, screen or ScreenConfig())
    candidates = [("screened", kp_s, acc_s)]
    # the screened set stands when the noise model's family-wise χ² gate, at the set's own scale, passes
    # every loop closure of it; otherwise the robust candidates compete with it
    gate = chi2_isf((1 - P_GATE) / L, 3) * folded.scale(kp_s, acc_s)
    if not acc_s.any() or (folded.residual2(kp_s)[acc_s] > gate).any():
        candidates += _robust_candidates(folded, L, cfg)
    score = [folded.normalised(kp, acc) for _, kp, acc in candidates]
    chosen, kp, accepted = candidates[int(np.argmin(score))]
    s = folded.scale(kp, accepted)
    labels = (loop_closure_groups(graph, lc_index, cfg.group_radius, (ids, p0), cfg.group_gate)
              if cfg.check_rounds > 0 else np.arange(L))
    accepted, kp, dropped = _group_check(folded, kp, accepted, labels, s)
    poses = folded.R.expand(kp)
    tiers = None
    if cfg.evidence:
        from .evidence import admitted_tiers

        labels_e = loop_closure_groups(graph, lc_index, cfg.group_radius, (ids, p0), cfg.group_gate)
        tiers = admitted_tiers(graph, ids, p0, lc_index, labels_e, among=accepted, later=True)
    robust = chosen == "robust"
    inside = np.ones(L, dtype=bool)  # the loop closures in the robust candidate's cost
    if tiers is not None:
        before, (evidence, later) = accepted, tiers
        accepted, kp, chosen = _evidence_step(folded, kp, accepted, evidence, s, chosen,
                                              rescue=None if robust else evidence | later)
        # out of the kernel's cost: every member of a group the veto dropped (the group is the unit);
        # groups the evidence did not judge (no trusted member) stay, weighed by the kernel
        inside = ~np.isin(labels_e, labels_e[before & ~accepted])
        poses = folded.R.expand(kp)
    if chosen == "evidence" or len(folded.R.key) < len(ids):
        poses, accepted = _polish(folded, graph, ids, poses, lc_index, accepted, robust, cfg.kernel, inside)
    return Verified(poses, accepted, folded.iterations, s, labels, dropped, chosen)


def _evidence_step(folded, kp, accepted, admitted, s: float, chosen: str, rescue=None):
    """Step 6 (``admitted``: the loop closures of the groups with an accepted member that are admitted;
    ``rescue``: those that may be taken back, None for none): (accepted, key poses, chosen).

    Veto: the accepted loop closures outside the admitted groups are dropped when they are inconsistent
    with the rest — dropping them lowers the total χ² of the least-squares solution by more than
    χ²_{3k}(1 − α) · s (k of them, s the set's scale, as for every gate here). Rescue: members of admitted
    groups that the χ² stages left out join when the rest accepts them under
    the stated noise — adding them raises the total χ² by at most χ²_{3k}(1 − α) (the gate never wider
    than the stated model; they already carry the evidence's independent vote). The groups without an
    accepted member are judged after the others (:func:`rsm_graph.study.evidence.admitted_tiers`), so
    they can be taken back but never change the veto. No rescue for the robust candidate: its kernel
    already weighs every loop closure."""
    drop = accepted & ~admitted
    add = np.zeros_like(accepted) if rescue is None else rescue & ~accepted
    if not drop.any() and not add.any():
        return accepted, kp, chosen
    kp0 = kp
    kp = folded.solve(accepted, start=kp)
    F = folded.total(kp, accepted)
    changed = False
    if drop.any():
        kept = accepted & ~drop
        kv = folded.solve(kept, start=kp)
        Fv = folded.total(kv, kept)
        if F - Fv > chi2_isf(1 - P_GATE, 3 * int(drop.sum())) * s:
            accepted, kp, F, changed = kept, kv, Fv, True
    if add.any():
        grown = accepted | add
        kg = folded.solve(grown, start=kp)
        if folded.total(kg, grown) - F <= chi2_isf(1 - P_GATE, 3 * int(add.sum())):
            accepted, kp, changed = grown, kg, True
    return (accepted, kp, "evidence") if changed else (accepted, kp0, chosen)


def _polish(folded, graph, ids, poses, lc_index, accepted, robust: bool, kernel: str, inside=None):
    """The chosen candidate's own cost on the full graph, from the expanded solution: folding is exact
    only to first order, and this removes its centimetres. Least squares on odometry + the accepted loop
    closures for the gated candidates; the robust kernel on the loop closures in ``inside`` (default all;
    the evidence step leaves out the groups it vetoed) for the robust one, its trusted set re-read at
    the result. The evidence step changes the candidate's set, never its cost. Warm-started, it takes a
    few iterations."""
    from .solve import FactorBank, to_values, values_to_array, whitened_residual2

    bank = FactorBank(graph)
    if not robust:
        inside = accepted
    elif inside is None:
        inside = np.ones(len(lc_index), dtype=bool)
    subset = np.sort(np.concatenate([np.nonzero(bank.odometry)[0], lc_index[inside]]))
    fg, _ = bank.factor_graph(ids[0], folded.R.dead[0], kernel if robust else "none", subset=subset)
    res, it = _lm(fg, to_values(ids, poses))
    folded.iterations += it
    poses = values_to_array(res)
    if robust:
        accepted, _ = _trusted_scale(whitened_residual2(graph, ids, poses, lc_index), kernel)
        accepted &= inside
    return poses, accepted


def _robust_candidates(folded, L: int, cfg: VerifyConfig) -> list:
    """Steps 2–4: Cauchy from dead reckoning (its trusted set), then the family-wise χ² gate and
    re-gated least squares."""
    kp = folded.solve(np.ones(L, bool), cfg.kernel, quick=True)
    r2 = folded.residual2(kp)
    trusted, s = _trusted_scale(r2, cfg.kernel)
    # family-wise: with L tests, a 1 − α/L quantile wrongly rejects α inliers in expectation (α = 1 − P_GATE)
    gate = chi2_isf((1 - P_GATE) / L, 3) * s
    accepted, kp2 = _regate(folded, kp, r2 <= gate, gate)
    return [("robust", kp, trusted), ("regated", kp2, accepted)]


def _screened(folded, graph, ids, p0, lc_index, cfg):
    """The screened method (:func:`rsm_graph.study.solve._screened`) on the folded graph: support screen,
    Geman-McClure stage (restarted from least squares if it stays in the dead-reckoning basin), loose
    gate, a second robust stage, then least squares re-gated by the robust fence. (accepted, key poses)"""
    from .groups import supported
    from .solve import CHI2_3DOF_999, regate, residual_scale, robust_fence2

    kernel = "geman_mcclure"
    sup = supported(graph, lc_index, cfg.support_radius, (ids, p0))
    if not sup.any():
        sup = np.ones(len(lc_index), dtype=bool)
    kp = folded.solve(sup, kernel, quick=True)
    r2 = folded.residual2(kp)
    if np.mean(r2[sup] <= CHI2_3DOF_999) < 0.5:
        kp = folded.solve(sup, kernel, start=folded.solve(sup, quick=True), quick=True)
        r2 = folded.residual2(kp)
    loose = r2 <= cfg.loose_gate * max(1.0, residual_scale(r2[sup]))
    kp = folded.solve(loose, kernel, start=kp, quick=True)
    r2 = folded.residual2(kp)
    accepted = r2 <= robust_fence2(r2[loose], cfg.fence_k)
    tried = accepted.copy()
    for _ in range(cfg.max_rounds):
        kp = folded.solve(accepted, start=kp)
        r2 = folded.residual2(kp)
        accepted, tried, settled = regate(accepted, tried, r2, robust_fence2(r2[accepted], cfg.fence_k),
                                          cfg.leverage_band)
        if settled:
            break
    return accepted, kp


class _Folded:
    """The folded graph (step 1) with its loop closures in ``lc_index`` order, solved on subsets of them;
    counts the LM iterations spent."""

    def __init__(self, graph, ids, p0, lc_index, cfg: VerifyConfig):
        self.R = R = reduce_graph(graph, (ids, p0))
        lcr = np.nonzero(~R.inlier)[0]                       # reduced-edge positions of the loop closures
        order = np.searchsorted(lc_index, R.edge_index[lcr])  # … and their positions in lc_index
        self.lcr = lcr[np.argsort(order)]                     # now lcr[k] is loop closure lc_index[k]
        self.inl = np.nonzero(R.inlier)[0]
        self.cfg = cfg
        self.iterations = 0

    def solve(self, mask, kernel="none", start=None, quick=False) -> np.ndarray:
        """Key poses with odometry + the loop closures in ``mask``; ``quick``: the reduced LM budget."""
        from .solve import to_values, values_to_array

        R, cfg = self.R, self.cfg
        fg = R.factor_graph(self.lcr[mask], kernel)
        res, it = _lm(fg, to_values(R.key_ids, R.dead[R.key] if start is None else start),
                      *((cfg.check_iterations, cfg.check_tol) if quick else ()))
        self.iterations += it
        return values_to_array(res)

    def residual2(self, kp) -> np.ndarray:
        """Squared whitened residual of every loop closure at key poses ``kp``."""
        return self.R.residual2(kp, self.lcr)

    def scale(self, kp, mask) -> float:
        """s of the accepted loop closures: median r² / median χ²₃, capped at 1."""
        if not mask.any():
            return 1.0
        return min(1.0, float(np.median(self.residual2(kp)[mask]) / CHI2_3_MEDIAN))

    def normalised(self, kp, mask) -> float:
        """Total χ² of odometry + the loop closures in ``mask`` over its expectation s · 3m (m accepted):
        of order 1 for a self-consistent set, ≫ 1 for a set that bends the odometry to fit wrong ones.
        The folded chains carry the χ² of their odometry (each chain edge is its chain's minimum)."""
        m = int(mask.sum())
        if m == 0:
            return np.inf
        return self.total(kp, mask) / (3 * m * max(self.scale(kp, mask), 1e-12))

    def total(self, kp, mask) -> float:
        """Total χ² of odometry + the loop closures in ``mask`` at key poses ``kp``."""
        return float(self.R.residual2(kp, np.concatenate([self.inl, self.lcr[mask]])).sum())


def _trusted_scale(r2: np.ndarray, kernel: str) -> tuple[np.ndarray, float]:
    """(loop closures the robust stage trusts (kernel weight ≥ 0.5), their scale s capped at 1)."""
    from ..backend import noise

    c = noise.KERNEL_DEFAULTS[kernel]
    trusted = r2 <= c * c  # Cauchy weight ≥ 0.5
    s = min(1.0, float(np.median(r2[trusted]) / CHI2_3_MEDIAN)) if trusted.any() else 1.0
    return trusted, s


def _regate(folded: _Folded, kp, accepted, gate: float):
    """Step 4: least squares on the accepted set, re-gated until stable; excluded near misses are
    re-tested inside the fit. Returns (accepted, key poses)."""
    from .solve import regate

    cfg = folded.cfg
    tried = accepted.copy()
    for _ in range(cfg.max_rounds):
        kp = folded.solve(accepted, start=kp)
        r2 = folded.residual2(kp)
        accepted, tried, settled = regate(accepted, tried, r2, gate, cfg.leverage_band)
        if settled:
            break
    return accepted, kp


def _group_check(folded: _Folded, kp, accepted, labels, s: float):
    """Step 5: per round, drop the group whose removal lowers the total χ² most beyond χ²_{3k}(99 %) · s.
    Returns (accepted, key poses, groups dropped)."""
    cfg = folded.cfg
    dropped = 0
    n_groups = max(1, len(np.unique(labels[accepted])))
    F = folded.total(kp, accepted)
    for _ in range(cfg.check_rounds):
        if not accepted.any():
            break
        worst, worst_excess, worst_kp = None, 0.0, None
        r2 = folded.residual2(kp)
        live = np.unique(labels[accepted])
        per_dof = np.array([r2[accepted & (labels == gl)].mean() for gl in live])
        for gl in live[np.argsort(-per_dof)][:cfg.check_groups]:
            members = accepted & (labels == gl)
            without = accepted & ~members
            k2 = folded.solve(without, start=kp, quick=True)
            excess = (F - folded.total(k2, without)) / (chi2_isf((1 - P_GATE) / n_groups, 3 * members.sum()) * s)
            if excess > 1.0 and excess > worst_excess:
                worst, worst_excess, worst_kp = gl, excess, k2
        if worst is None:
            break
        accepted &= labels != worst
        kp = folded.solve(accepted, start=worst_kp)
        F = folded.total(kp, accepted)
        dropped += 1
    return accepted, kp, dropped


def normalised_chi2(graph, ids, poses, accepted, lc_index) -> float:
    """Total χ² of odometry + accepted loop closures over its χ² expectation s · 3m (m accepted, s their
    scale capped at 1, as for the gates): of order 1 for a self-consistent set, ≫ 1 for a set that bends the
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
    from .solve import to_values, values_to_array

    L = len(lc_index)
    if L == 0:
        return chi2_isf(1 - P_GATE, 3)
    R = reduce_graph(graph, (ids, p0))
    lcr = np.nonzero(~R.inlier)[0]
    res, _ = _lm(R.factor_graph(lcr, kernel), to_values(R.key_ids, R.dead[R.key]), 30, 1e-3)
    r2 = R.residual2(values_to_array(res), lcr)
    _trusted, s = _trusted_scale(r2, kernel)
    return chi2_isf((1 - P_GATE) / L, 3) * s
