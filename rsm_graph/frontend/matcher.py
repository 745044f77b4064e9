"""``match_scans``: robust SE(2) scan matching.

    guess ──► [correlative search, only if needed] ──► IRLS Gauss–Newton loop:
        transform source ─► k-d tree correspondences (gate ↓ annealed, trimmed)
        ─► residual rows (point-to-line / point-to-point) ─► scale σ̂ (MAD or EM)
        ─► weights w = ψ(s)/s (or EM responsibilities) × prior ─► solve JᵀWJ ξ = −JᵀWr
        ─► T ← T ∘ Exp(ξ)   (the increment is composed on the right of the *current* estimate)
    ──► [optional graduated robustness on the selected solution: the same loop again with a redescending
         final_kernel, kept only if the median residual drops beyond its sampling noise and min_sigma]
    ──► final evaluation at the solution: inliers, covariance (calibrated), conditioning, degeneracy.

Why a second stage can help: Cauchy still gives far residuals some weight, which widens the basin from a
poor guess, but the same tail lets a large moving body pull the converged pose by centimetres; the
Geman–McClure weight falls as 1/s⁴ instead of 1/s², so once the pose is in the basin movers stop pulling.
Kept unconditionally it would also re-weight good fits, trading efficiency for nothing; hence the gate (the
median-residual test) and ``final_max_inlier_ratio`` (MatchConfig), which leave well-fitting matches alone.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .. import se2
from . import kernels
from .config import MatchConfig
from .correspondences import Correspondences, Target, check_points, prepare_target, thin_along_scan
from .covariance import UNINFORMATIVE, beam_order, conditioning, covariance, hessian
from .evaluation import Evaluation
from .result import MatchResult

_DEFAULT = MatchConfig()
_N_CANDIDATES = 3   # correlative winners refined locally when the search runs
_REFINE_RATIO = 0.8  # ... if their correlative score is at least this fraction of the best one's


def _guess_vector(initial_guess) -> np.ndarray:
    if initial_guess is None:
        return np.zeros(3)
    v = se2.from_pose2(initial_guess)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ValueError(f"initial_guess: expected a finite (x, y, theta), got {initial_guess!r}")
    return v


def _prior(prior_weights, n: int) -> np.ndarray | None:
    if prior_weights is None:
        return None
    w = np.asarray(prior_weights, dtype=float)
    if w.shape != (n,):
        raise ValueError(f"prior_weights: expected shape ({n},), got {w.shape}")
    if not np.isfinite(w).all() or (w < 0).any() or (w > 1).any():
        raise ValueError("prior_weights: values must be finite and in [0, 1]")
    return w


def _failed(pose, n, history, iterations, searched) -> MatchResult:
    return MatchResult(pose=se2.canonical(pose), covariance=UNINFORMATIVE.copy(), inlier_ratio=0.0,
                       condition_number=float("inf"), degenerate=True, weak_direction=None,
                       converged=False, iterations=iterations, weights=np.zeros(n),
                       dynamic=np.ones(n, dtype=bool), cost_history=tuple(history), searched=searched)


def refine(source, target: Target, pose0, cfg: MatchConfig, prior=None, searched=False,
           keep=None, graduate=True) -> MatchResult:
    """The local IRLS Gauss–Newton loop from ``pose0`` and the final evaluation at its solution.

    ``keep`` (indices) restricts the iterations to a thinned source; the final evaluation (weights,
    inliers, covariance) always uses every source point. ``graduate``: then apply the config's
    final_kernel stage (see :func:`_graduate`).
    """
    result, state = _refine(source, target, pose0, cfg, prior, searched, keep)
    return _graduate(result, state, source, target, cfg, prior, keep) if graduate else result


def _refine(source, target, pose0, cfg, prior, searched, keep):
    """:func:`refine` without the final stage; also returns the loop state it ended in."""
    state = _Loop(np.asarray(pose0, dtype=float).copy(), cfg.max_correspondence_distance, (None, 0.8))
    return _run(state, source, target, cfg, prior, searched, keep), state


def _subset(source, prior, keep):
    if keep is None:
        return source, prior
    return source[keep], None if prior is None else prior[keep]


def _run(state: _Loop, source, target, cfg, prior, searched, keep) -> MatchResult:
    """One IRLS stage from ``state`` on the (thinned) source, then the final evaluation on every point."""
    sub, sub_prior = _subset(source, prior, keep)
    if not _iterate(state, sub, target, cfg, sub_prior):
        return _failed(state.pose, len(source), state.history, state.iterations, searched)
    return _conclude(state, source, target, cfg, prior, searched, keep)


def _conclude(state: _Loop, source, target, cfg, prior, searched, keep) -> MatchResult:
    if state.last is not None and keep is None:
        # the last evaluation is (to tolerance) at the solution and covers every point
        return _finish(state.pose, source, target, state.gate, cfg, prior, state.em_state, state.history,
                       state.iterations, True, searched, state.last)
    return _finish(state.pose, source, target, state.gate, cfg, prior, state.em_state, state.history,
                   state.iterations, state.converged, searched, polish=keep is not None)


def _graduate(result: MatchResult, first: _Loop, source, target, cfg: MatchConfig, prior, keep) -> MatchResult:
    """Graduated robustness: continue from the first stage's last evaluation with the redescending
    final_kernel, and keep that stage's solution only if it fits clearly tighter (:func:`_fits_tighter`).
    Applied once, to the selected solution, so the global search's other candidates do not pay for it."""
    ev = first.final
    if (cfg.final_kernel in ("none", cfg.kernel) or cfg.kernel == "em" or result.residuals is None
            or ev is None or not result.inlier_ratio < cfg.final_max_inlier_ratio):
        return result
    final_cfg = replace(cfg, kernel=cfg.final_kernel, k=None)
    sub, sub_prior = _subset(source, prior, keep)
    # the first iteration re-weights the first stage's last evaluation (same pairs and rows, one tiny
    # step before its solution), so a good fit that the final kernel leaves alone costs no extra query
    state = _Loop(ev.pose, first.gate, first.em_state)
    state.history, state.iterations = list(first.history), first.iterations
    if not (_iterate(state, sub, target, final_cfg, sub_prior, ev.reweighted(final_cfg, sub_prior))
            and _fits_tighter(state.final.residuals, ev.residuals, cfg.final_accept_z, cfg.min_sigma)):
        return result
    return _conclude(state, source, target, final_cfg, prior, result.searched, keep)


# relative standard error of the sample median of n half-normal values is 1.1664 / sqrt(n)
# (1 / (2 f(m) sqrt(n)) / m at the median m = 0.6745 sigma); a difference of two such medians: sqrt(2) times that
_MEDIAN_DIFF_SE = np.sqrt(2.0) * 1.1664


def _fits_tighter(second: np.ndarray, first: np.ndarray, z: float, floor: float) -> bool:
    """Does the final stage's pose explain the data clearly better than the first stage's? Judged by the
    median absolute residual (per row dimension) of the matched points at the final gate, which does not
    depend on the kernel: a redescending kernel that escaped a mover-inflated fit lowers it a lot, one that merely
    re-weighted the inliers of a good fit moves it by sampling noise (then the first stage's more
    efficient estimate stands). "A lot" = more than z standard errors of a difference of two medians
    (conservative: both medians come from nearly the same points, so their difference varies less) and
    more than ``floor`` (min_sigma) in metres: below the scale floor residual differences are not
    resolved (near-identical real scans fit to a millimetre either way; a relative drop there says
    nothing about movers)."""
    if z < 0:
        return True
    if first.size == 0 or second.size == 0:
        return False
    m1, m2 = float(np.median(first)), float(np.median(second))
    return bool(m1 - m2 > max(floor, z * _MEDIAN_DIFF_SE / np.sqrt(first.size) * m1))


class _Loop:
    """State carried through the IRLS stages of one refinement."""

    def __init__(self, pose, gate, em_state):
        self.pose, self.gate, self.em_state = pose, gate, em_state
        self.history: list[float] = []
        self.iterations = 0
        self.converged = False
        self.last: Evaluation | None = None   # an evaluation at the solution usable by _finish as is
        self.final: Evaluation | None = None  # the stage's last evaluation (at most one small step away)
        self.reuse: Correspondences | None = None   # pairs still valid at ``pose`` (the last step was tiny)


def _iterate(state: _Loop, source, target: Target, cfg: MatchConfig, prior,
             start: Evaluation | None = None) -> bool:
    """One IRLS stage from ``state`` (updated in place); False if the rows stop determining a step.
    ``start``: an evaluation at ``state.pose`` to use for the first iteration."""
    prev_cost = prev_eta = None
    reach = float(np.sqrt(np.max(np.einsum("ij,ij->i", source, source))))
    reuse = state.reuse
    state.converged, state.last = False, None
    pose, gate = state.pose, state.gate
    for _ in range(cfg.max_iterations):
        state.iterations += 1
        ev = start or Evaluation(pose, source, target, gate, cfg, prior, state.em_state, reuse)
        start = None
        state.final = ev
        state.em_state = ev.em_state
        xi = ev.step()
        if xi is None:
            state.pose, state.gate = pose, gate
            return False
        state.history.append(ev.cost)
        pose = se2.retract_one(pose, xi)
        eta = len(ev.matched) / len(source)
        at_final_gate = gate <= cfg.min_correspondence_distance
        small = (np.hypot(xi[0], xi[1]) < cfg.tolerance_translation
                 and abs(xi[2]) < cfg.tolerance_rotation)
        flat = (prev_cost is not None and prev_cost > 0
                and abs(prev_cost - ev.cost) / prev_cost < cfg.tolerance_cost
                and abs(eta - prev_eta) < 1e-3)
        # no point moved by more than |v| + |ω|·reach: tiny steps keep the correspondences (a k-d tree
        # query is the costliest part of an iteration, and near convergence it returns the same pairs)
        moved_by = float(np.hypot(xi[0], xi[1]) + abs(xi[2]) * reach)
        reuse = ev.corr if moved_by < cfg.reuse_distance and cfg.keep_ratio == 1.0 else None
        if at_final_gate and (small or flat):
            state.converged = True
            if small and cfg.keep_ratio == 1.0:
                state.last = ev
            break
        prev_cost, prev_eta = ev.cost, eta
        # anneal, and shrink at once to a few robust sigmas when the fit is already good (good guesses
        # then converge in a handful of iterations; poor ones keep the wide gate while sigma is large)
        gate = max(cfg.min_correspondence_distance, min(gate * cfg.anneal, cfg.gate_sigmas * ev.sigma))
    state.pose, state.gate, state.reuse = pose, gate, reuse
    return True


def _finish(pose, source, target, gate, cfg, prior, em_state, history, iterations, converged, searched,
            ev=None, polish=False):
    if ev is None:
        # judged without trimming: trimming steers the iterations, but a trimmed point may be an inlier
        final_cfg = cfg if cfg.keep_ratio == 1.0 else replace(cfg, keep_ratio=1.0)
        ev = Evaluation(pose, source, target, gate, final_cfg, prior, em_state)
        if polish:
            # the iterations ran on a thinned source: one Gauss–Newton step on every point makes the
            # estimate the one the covariance below describes (the step is ~1 mm, so the evaluation
            # made before it still stands for weights, inliers and the covariance)
            xi = ev.step()
            if xi is not None:
                pose = se2.retract_one(pose, xi)
    n = len(source)
    if np.count_nonzero(ev.w) < 3:
        return _failed(pose, n, history, iterations, searched)
    inlier = np.zeros(n, dtype=bool)
    tau = min(cfg.inlier_sigmas * ev.sigma, cfg.inlier_distance)
    inlier[ev.matched] = ev.m <= tau * np.sqrt(ev.d)
    # radius of gyration about the weighted centroid: the lever arm that turns radians into metres
    # (a rigid motion does not change it, so the source frame serves as well as the target frame)
    pw = ev.point_weights
    sw = float(pw.sum())
    centre = (pw @ source) / sw
    d = source - centre
    length = float(np.sqrt((pw @ np.einsum("ij,ij->i", d, d)) / sw))
    h = ev.h if ev.h is not None else hessian(ev.jac, ev.w)
    cov, sigma2, _ = covariance(ev.jac, ev.r, ev.w, beam_order(source)[ev.rows.point], length, cfg.covariance,
                                cfg.covariance_block, cfg.min_sigma, h=h, dpsi_w=_dpsi_rows(ev, cfg, prior))
    cond, degenerate, weak = conditioning(h, length, cfg.degeneracy_condition)
    if not (np.isfinite(pose).all() and np.isfinite(cov).all()):
        return _failed(pose, n, history, iterations, searched)
    residuals = np.full(n, np.inf)
    residuals[ev.matched] = ev.m / np.sqrt(ev.d)
    dynamic = ~inlier
    if prior is not None:
        dynamic |= prior < 0.5
    return MatchResult(pose=se2.canonical(pose), covariance=cov, inlier_ratio=float(inlier.mean()),
                       condition_number=cond, degenerate=degenerate, weak_direction=weak,
                       converged=converged, iterations=iterations, weights=pw,
                       dynamic=dynamic, cost_history=tuple(history), sigma=float(np.sqrt(sigma2)),
                       searched=searched, residuals=residuals)


def _dpsi_rows(ev: Evaluation, cfg: MatchConfig, prior) -> np.ndarray | None:
    """prior × ψ'(s) per residual row at the final evaluation (None for EM, whose weights are
    responsibilities, not a kernel's ψ/s). A point-to-point pair uses its 2-D magnitude for both rows,
    as its IRLS weight does."""
    if cfg.kernel == "em":
        return None
    c = cfg.k if cfg.k is not None else kernels.DEFAULT_K[cfg.kernel]
    d = kernels.dpsi(cfg.kernel, ev.m / ev.sigma, c)
    if prior is not None:
        d = d * prior[ev.matched]
    if len(ev.rows.point) == len(ev.matched):
        return d
    per_point = np.zeros(ev.n)
    per_point[ev.matched] = d
    return per_point[ev.rows.point]


def _trusted(local: MatchResult, guess, cfg: MatchConfig) -> bool:
    """Can 'auto' skip the global search? Only if the local match converged with enough inliers and
    stayed near the guess: a large correction means the guess was poor, so its basin is suspect."""
    if not local.converged or local.inlier_ratio < cfg.auto_min_inlier_ratio:
        return False
    d = se2.between(guess, local.pose_vector())
    return bool(np.hypot(d[0], d[1]) <= cfg.auto_max_correction[0] and abs(d[2]) <= cfg.auto_max_correction[1])


def _inliers_at(result: MatchResult, tau: float, keep) -> float:
    res = result.residuals if keep is None else result.residuals[keep]
    return float(np.mean(res <= tau))


def _best(results: list[MatchResult], cfg: MatchConfig, keep=None) -> MatchResult:
    """The solution with the most inliers, all counted at one common threshold: a wrong alignment has
    a larger sigma and would otherwise buy itself inliers with a looser threshold. Inliers are counted
    on the source thinned to even spacing (``keep``), so they measure how much of the observed surface
    a pose explains, not how many beams: a nearby cart hit by many beams must not outvote the walls.
    The first result (the local solution, nearest the caller's guess) wins near-ties."""
    ok = [r for r in results if r.residuals is not None]
    if not ok:
        return results[0]
    tau = min(cfg.inlier_distance, cfg.inlier_sigmas * min(r.sigma for r in ok))
    scores = [_inliers_at(r, tau, keep) for r in ok]
    best = int(np.argmax(scores))
    return ok[0] if scores[0] >= scores[best] - 0.02 else ok[best]


def match_scans(source, target, initial_guess=None, config: MatchConfig | None = None,
                prior_weights=None, *, initial_search: str | None = None) -> MatchResult:
    """Estimate target_T_source, the pose that maps source-frame points into the target frame.

    ``target`` may be an (M, 2) array or a :class:`~rsm_graph.frontend.correspondences.Target` from
    :func:`prepare_target` (reuse one across many sources). ``initial_search`` overrides the config's
    ``initial_search`` for this call (e.g. ``"always"`` when the caller knows its guess is poor).
    Raises ValueError on malformed input; a failed match returns ``converged=False``, never NaN.
    """
    cfg = config or _DEFAULT
    src = check_points(source, "source")
    tgt = target if isinstance(target, Target) else prepare_target(target, cfg)
    prior = _prior(prior_weights, len(src))
    guess = _guess_vector(initial_guess)
    mode = initial_search or cfg.initial_search
    if mode not in ("auto", "always", "never"):
        raise ValueError(f"initial_search: expected auto, always or never, got {mode!r}")
    keep = thin_along_scan(src, cfg.source_spacing)
    runs = [] if mode == "always" else [_refine(src, tgt, guess, cfg, prior, False, keep)]
    if not (mode == "never" or (mode == "auto" and _trusted(runs[0][0], guess, cfg))):
        starts = list(_search(src, tgt, guess, cfg)[:_N_CANDIDATES])
        if cfg.search_thinned and keep is not None:
            # the same search scored on the evenly spaced source, the measure _best judges by: the two
            # disagree where dense close-range returns (a cart, a near wall) dominate the beam count
            starts += _search(src[keep], tgt, guess, cfg)[:_N_CANDIDATES]
        for n, start in enumerate(starts):
            # the two searches often share a winner (the same grid pose, bit for bit): its refinement
            # would be the same computation again, with the same result
            if not any(np.array_equal(start, s) for s in starts[:n]):
                runs.append(_refine(src, tgt, start, cfg, prior, True, keep))
    best = _best([r for r, _ in runs], cfg, keep)
    if best.residuals is None:
        # no run determined a pose: the scans say nothing, so the answer is the caller's guess (with the
        # uninformative covariance), not wherever the last under-determined steps drifted to
        return replace(best, pose=se2.canonical(guess))
    state = next(st for r, st in runs if r is best)
    return _graduate(best, state, src, tgt, cfg, prior, keep)


def _search(src, tgt: Target, guess, cfg: MatchConfig) -> tuple:
    if cfg.search_method == "branch_bound":
        from .branch_bound import branch_bound_search, grids_for

        res = branch_bound_search(src, grids_for(tgt, cfg.search_resolution), guess, cfg.search_window_xy,
                                  cfg.search_window_theta, candidates=_N_CANDIDATES, min_ratio=_REFINE_RATIO)
    else:
        from .correlative import correlative_search

        res = correlative_search(src, tgt.points, guess, cfg.search_window_xy, cfg.search_window_theta,
                                 cfg.search_resolution, cache=True)
    # a start scoring far below the winner's is not worth a robust refinement
    return tuple(c for c, s in zip(res.candidates, res.candidate_scores) if s >= _REFINE_RATIO * res.score)
