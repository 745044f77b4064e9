"""Trajectory error metrics: the Freiburg relation metric, ATE after SE(2) alignment, and RPE.

All poses are (x, y, θ) rows in the conventions of :mod:`rsm_graph.se2`.

* :func:`relation_error` — Kümmerle et al. 2009: for every ground-truth relation (t1, t2, δ*),
  error = δ*⁻¹ ∘ (pose(t1)⁻¹ ∘ pose(t2)); statistics of |translation| (m) and |rotation| (deg) and of their
  squares. It compares relative motions only, so it needs no global alignment and no reference trajectory.
* :func:`ate` — absolute trajectory error of matched poses after the rigid SE(2) transform that best
  aligns the estimate to the reference in the least-squares sense (Umeyama without scale).
* :func:`rpe` — relative pose error over index offsets ``delta``: ref_rel⁻¹ ∘ est_rel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import se2


@dataclass(frozen=True)
class RelationError:
    trans_mean: float     # m
    trans_std: float
    rot_mean_deg: float   # deg
    rot_std_deg: float
    trans2_mean: float    # m²
    trans2_std: float
    rot2_mean: float      # deg²
    rot2_std: float
    n_used: int
    n_missing: int        # relations with a stamp that has no trajectory pose within tol


@dataclass(frozen=True)
class ATE:
    rmse: float           # m, translation after alignment
    mean: float
    median: float
    max: float
    rot_rmse_deg: float   # heading error after alignment
    n: int
    alignment: np.ndarray  # (x, y, θ) applied on the left of the estimate: ref ≈ alignment ∘ est


@dataclass(frozen=True)
class RPE:
    trans_rmse: float
    trans_mean: float
    trans_median: float
    trans_max: float
    rot_rmse_deg: float
    rot_mean_deg: float
    n: int
    delta: int


def nearest_index(stamps, query, tol: float) -> np.ndarray:
    """Index of the stamp nearest to each query stamp, or -1 when none lies within ``tol`` seconds."""
    stamps = np.asarray(stamps, dtype=float)
    query = np.asarray(query, dtype=float)
    if stamps.size == 0:
        return np.full(query.shape, -1, dtype=int)
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    pos = np.searchsorted(s, query)
    lo = np.clip(pos - 1, 0, len(s) - 1)
    hi = np.clip(pos, 0, len(s) - 1)
    pick = np.where(np.abs(s[hi] - query) < np.abs(s[lo] - query), hi, lo)
    ok = np.abs(s[pick] - query) <= tol
    return np.where(ok, order[pick], -1)


def associate(stamps_a, stamps_b, tol: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (ia, ib) matching each stamp of a to the nearest stamp of b within ``tol``."""
    ib = nearest_index(stamps_b, stamps_a, tol)
    ia = np.nonzero(ib >= 0)[0]
    return ia, ib[ia]


def _mean_std(x: np.ndarray) -> tuple[float, float]:
    if x.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(x)), float(np.std(x))


def relation_error(stamps, poses, relations, tol: float = 1e-3) -> RelationError:
    """Kümmerle et al. 2009 relation metric of trajectory (stamps (N,), poses (N,3)) on ``relations``."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    i1 = nearest_index(stamps, relations.t1, tol)
    i2 = nearest_index(stamps, relations.t2, tol)
    ok = (i1 >= 0) & (i2 >= 0)
    est_rel = se2.between(poses[i1[ok]], poses[i2[ok]])
    err = se2.between(relations.rel[ok], est_rel)
    t = np.hypot(err[:, 0], err[:, 1])
    r = np.degrees(np.abs(se2.wrap_angle(err[:, 2]))) if len(err) else np.zeros(0)
    tm, ts = _mean_std(t)
    rm, rs = _mean_std(r)
    t2m, t2s = _mean_std(t * t)
    r2m, r2s = _mean_std(r * r)
    return RelationError(tm, ts, rm, rs, t2m, t2s, r2m, r2s, int(ok.sum()), int((~ok).sum()))


def align_se2(est_xy, ref_xy) -> np.ndarray:
    """The rigid transform (x, y, θ) minimising Σ |R est_i + t − ref_i|² (closed form, no scale)."""
    a = np.asarray(est_xy, dtype=float)[:, :2]
    b = np.asarray(ref_xy, dtype=float)[:, :2]
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - ma, b - mb
    # maximise Σ b·(R a): θ = atan2(Σ a×b, Σ a·b)
    theta = np.arctan2(np.sum(a0[:, 0] * b0[:, 1] - a0[:, 1] * b0[:, 0]), np.sum(a0 * b0))
    t = mb - se2.rot(theta) @ ma
    return np.array([t[0], t[1], theta])


def ate(est, ref, align: bool = True) -> ATE:
    """ATE of matched poses est (N,3) against ref (N,3)."""
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    if est.shape != ref.shape:
        raise ValueError(f"ate: estimate has {len(est)} poses, reference {len(ref)}")
    if len(est) == 0:
        raise ValueError("ate: no poses to compare")
    T = align_se2(est, ref) if align and len(est) >= 2 else np.zeros(3)
    aligned = se2.compose(T, est)
    d = np.hypot(*(aligned[:, :2] - ref[:, :2]).T)
    dth = se2.wrap_angle(aligned[:, 2] - ref[:, 2])
    return ATE(rmse=float(np.sqrt(np.mean(d * d))), mean=float(d.mean()), median=float(np.median(d)),
               max=float(d.max()), rot_rmse_deg=float(np.degrees(np.sqrt(np.mean(dth * dth)))),
               n=len(d), alignment=T)


def relative_errors(est, ref, i, j) -> tuple[np.ndarray, np.ndarray]:
    """|translation| (m) and |rotation| (deg) of ref(i→j)⁻¹ ∘ est(i→j) for the index pairs (i, j)."""
    err = se2.between(se2.between(ref[i], ref[j]), se2.between(est[i], est[j]))
    return np.hypot(err[:, 0], err[:, 1]), np.degrees(np.abs(se2.wrap_angle(err[:, 2])))


def rpe(est, ref, delta: int = 1) -> RPE:
    """Relative pose error of matched poses over index offset ``delta`` (no alignment needed)."""
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    if est.shape != ref.shape:
        raise ValueError(f"rpe: estimate has {len(est)} poses, reference {len(ref)}")
    if delta < 1 or len(est) <= delta:
        raise ValueError(f"rpe: need more than delta={delta} poses, got {len(est)}")
    i = np.arange(len(est) - delta)
    t, r = relative_errors(est, ref, i, i + delta)
    return RPE(trans_rmse=float(np.sqrt(np.mean(t * t))), trans_mean=float(t.mean()),
               trans_median=float(np.median(t)), trans_max=float(t.max()),
               rot_rmse_deg=float(np.sqrt(np.mean(r * r))), rot_mean_deg=float(r.mean()), n=len(t),
               delta=delta)
