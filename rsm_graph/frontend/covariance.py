"""Match uncertainty: σ̂²(JᵀWJ)⁻¹, its calibration, and degeneracy from the conditioning of JᵀWJ.

Why calibrate: the raw formula assumes independent residuals, but neighbouring beams see the same
surface patch, share target points and normals, and point-to-line ignores the along-line discretisation
error, so their residual errors are positively correlated and the raw Hessian is over-confident. The
calibrated estimate measures that correlation from the data with a cluster-robust ("sandwich") estimate
over blocks of consecutive beams, Σ_s = H⁻¹ (Σ_b g_b g_bᵀ) H⁻¹ with g_b = Σ_{i∈b} wᵢ Jᵢᵀ rᵢ, and
applies it as a variance-inflation factor f = tr(Σ_raw⁻¹ Σ_s)/3 ≥ 1 on the raw covariance. Using a
scalar factor keeps the raw shape: directions the scan does not observe stay as loose as the Hessian
says (the sandwich alone is unreliable exactly there, where H and the g_b are both near zero).

The sandwich's bread is the M-estimator's curvature Σ ψ'(sᵢ) JᵢJᵢᵀ, not the IRLS matrix JᵀWJ (Huber
1981, §7.6): ψ' ≤ w = ψ/s for every kernel here, so the calibrated estimate also carries κ² with
κ = Σw/Σψ' (:func:`bread_factor`; about 1.2 for Cauchy on Gaussian residuals). With both parts the
meat may come out below σ̂² JᵀWJ (w < 1 shrinks it); only the product is floored at the raw value.
Measured on 200 static ray-cast pairs (benchmarks/frontend.py §4; ideal mean 3, median 2.37): raw
mean 4.65 / median 3.19; the block sandwich alone inflated it by only ~1.01; with the bread
correction mean 4.02 / median 2.87. Still ~1.2-1.3x over-confident, mostly from a tail of a few pairs.
"""
from __future__ import annotations

import numpy as np

UNINFORMATIVE = np.diag([1e4, 1e4, 1e2])  # finite stand-in for "no information" (failed matches)


def hessian(jac: np.ndarray, w: np.ndarray) -> np.ndarray:
    jw = jac * w[:, None]
    return jw.T @ jac


def balance(length: float) -> np.ndarray:
    """D with ξ' = D ξ: θ in units of metres moved at the scan's radius of gyration."""
    return np.diag([1.0, 1.0, max(float(length), 1e-3)])


def conditioning(h: np.ndarray, length: float, threshold: float):
    """(condition number, degenerate, weak direction in x, y, θ or None) of the balanced JᵀWJ."""
    d_inv = np.linalg.inv(balance(length))
    hb = d_inv @ h @ d_inv
    vals, vecs = np.linalg.eigh(hb)
    lmax = vals[-1]
    if not np.isfinite(lmax) or lmax <= 0:
        return float("inf"), True, None
    cond = float(lmax / max(vals[0], lmax * 1e-15))
    degenerate = cond > threshold
    weak = None
    if degenerate:
        v = d_inv @ vecs[:, 0]
        v = v / np.linalg.norm(v)
        # a canonical sign makes the direction reproducible (largest component positive)
        weak = v if v[np.argmax(np.abs(v))] >= 0 else -v
    return cond, bool(degenerate), weak


def safe_inverse(h: np.ndarray) -> np.ndarray:
    """Inverse through the eigen-decomposition with eigenvalues floored, so that an unobservable
    direction yields a large but finite variance rather than inf/NaN."""
    vals, vecs = np.linalg.eigh(0.5 * (h + h.T))
    lmax = max(float(vals[-1]), 1e-12)
    vals = np.maximum(vals, lmax * 1e-10)
    return (vecs / vals) @ vecs.T


def residual_variance(r: np.ndarray, w: np.ndarray, n_params: int = 3) -> float:
    """Weighted residual variance Σ w r² / (Σ w − p)."""
    sw = float(np.sum(w))
    return float(np.sum(w * r * r) / max(sw - n_params, 1.0))


def beam_order(source: np.ndarray) -> np.ndarray:
    """(N,) position of each source point in bearing order about the source frame's origin (the sensor).

    The sandwich's blocks must be runs of neighbouring beams, which see the same surface patch; the
    source points need not come in beam order (a voxel grid returns them in cell order, where
    consecutive points lie on different surfaces and a block's residual errors look independent).
    For a local map of several scans in one keyframe's frame, bearing order groups the points that
    see one surface patch from about the same direction."""
    src = np.asarray(source, dtype=float).reshape(-1, 2)
    order = np.argsort(np.arctan2(src[:, 1], src[:, 0]), kind="stable")
    rank = np.empty(len(src), dtype=np.int64)
    rank[order] = np.arange(len(src))
    return rank


def inflation_factor(jac, r, w, point, h_inv, sigma2: float, block: int, floor: float = 1.0) -> float:
    """Variance-inflation factor of the block sandwich over the raw estimate (≥ ``floor``); ``point``:
    per residual row, the position of its source point in beam order (:func:`beam_order`)."""
    if sigma2 <= 0:
        return 1.0
    g = jac * (w * r)[:, None]
    blocks = point // max(block, 1)
    n_blocks = int(blocks.max()) + 1 if len(blocks) else 0
    if n_blocks < 4:
        return 1.0
    # one bincount over (block, component) pairs sums each block's gradient
    flat = (3 * blocks[:, None] + np.arange(3)).ravel()
    gb = np.bincount(flat, weights=g.ravel(), minlength=3 * n_blocks).reshape(n_blocks, 3)
    used = np.any(gb != 0.0, axis=1).sum()
    meat = gb.T @ gb * (used / max(used - 1, 1))
    f = float(np.trace(meat @ h_inv)) / (3.0 * sigma2)
    return max(f, floor) if np.isfinite(f) else 1.0


def bread_factor(w, dpsi_w, cap: float = 10.0) -> float:
    """κ = Σ wᵢ / Σ ψ'ᵢ: how much flatter the robust cost is than the IRLS Hessian JᵀWJ says.

    The IRLS weights w = ψ(s)/s give the step, but the curvature of the M-estimator's cost is
    Σ ψ'(sᵢ) JᵢJᵢᵀ (Huber 1981, §7.6). For every kernel here ψ' ≤ w (a redescender's ψ' even turns
    negative where it rejects), so (JᵀWJ)⁻¹ understates the variance by κ² ≥ 1 in the sandwich
    (ΣψᵢJᵢ)(…)ᵀ bread. Scalar, like the block factor, so the Hessian's shape is kept; capped because
    Σψ' → 0 means the solution sits where the kernel rejects almost everything.
    """
    sw, sd = float(np.sum(w)), float(np.sum(dpsi_w))
    if not (sw > 0 and np.isfinite(sd)) or sd <= sw / cap:
        return cap if sw > 0 else 1.0
    return max(sw / sd, 1.0)


def covariance(jac, r, w, point, length: float, mode: str, block: int, min_sigma: float = 0.0, h=None,
               dpsi_w=None):
    """(covariance 3x3, sigma², inflation factor) at the solution.

    sigma is floored at ``min_sigma``: noise-free data would otherwise give a zero covariance, i.e.
    infinite confidence, even along directions the scan does not observe at all. ``h`` may pass
    JᵀWJ when the caller has it already. ``dpsi_w`` (per row, prior × ψ'(s)) enables the M-estimator
    bread correction κ² of :func:`bread_factor` in the calibrated mode.
    """
    if h is None:
        h = hessian(jac, w)
    h_inv = safe_inverse(h)
    sigma2 = max(residual_variance(r, w), min_sigma ** 2)
    cov = sigma2 * h_inv
    f = 1.0
    if mode == "calibrated":
        if dpsi_w is None:
            f = inflation_factor(jac, r, w, point, h_inv, sigma2, block)
        else:
            # the full M-estimator sandwich: its meat Σ_b g_b g_bᵀ (g = w r J = σ ψ J) is smaller than
            # σ̂² JᵀWJ when w < 1, its bread larger by κ; only the product is floored at the raw value
            f = inflation_factor(jac, r, w, point, h_inv, sigma2, block, floor=0.0)
            f = max(f * bread_factor(w, dpsi_w) ** 2, 1.0)
        cov = f * cov
    cov = 0.5 * (cov + cov.T)
    return cov, sigma2, f
