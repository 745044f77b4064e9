"""Match uncertainty: σ̂²(JᵀWJ)⁻¹, its calibration, and degeneracy from the conditioning of JᵀWJ.

Why calibrate: the raw formula assumes independent residuals, but neighbouring beams see the same
surface patch, share target points and normals, and point-to-line ignores the along-line discretisation
error, so their residual errors are positively correlated and the raw Hessian is over-confident. The
calibrated estimate measures that correlation from the data with a cluster-robust ("sandwich") estimate
over blocks of consecutive beams, Σ_s = H⁻¹ (Σ_b g_b g_bᵀ) H⁻¹ with g_b = Σ_{i∈b} wᵢ Jᵢᵀ rᵢ, and
applies it as a variance-inflation factor f = tr(Σ_raw⁻¹ Σ_s)/3 ≥ 1 on the raw covariance. Using a
scalar factor keeps the raw shape: directions the scan does not observe stay as loose as the Hessian
says (the sandwich alone is unreliable exactly there, where H and the g_b are both near zero).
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


def inflation_factor(jac, r, w, point, h_inv, sigma2: float, block: int) -> float:
    """Variance-inflation factor of the block sandwich over the raw estimate (≥ 1)."""
    if sigma2 <= 0:
        return 1.0
    g = jac * (w * r)[:, None]
    blocks = point // max(block, 1)
    n_blocks = int(blocks.max()) + 1 if len(blocks) else 0
    if n_blocks < 4:
        return 1.0
    gb = np.stack([np.bincount(blocks, weights=g[:, k], minlength=n_blocks) for k in range(3)], axis=1)
    used = np.any(gb != 0.0, axis=1).sum()
    meat = gb.T @ gb * (used / max(used - 1, 1))
    f = float(np.trace(meat @ h_inv)) / (3.0 * sigma2)
    return max(f, 1.0) if np.isfinite(f) else 1.0


def covariance(jac, r, w, point, length: float, mode: str, block: int, min_sigma: float = 0.0):
    """(covariance 3x3, sigma², inflation factor) at the solution.

    sigma is floored at ``min_sigma``: noise-free data would otherwise give a zero covariance, i.e.
    infinite confidence, even along directions the scan does not observe at all.
    """
    h = hessian(jac, w)
    h_inv = safe_inverse(h)
    sigma2 = max(residual_variance(r, w), min_sigma ** 2)
    cov = sigma2 * h_inv
    f = 1.0
    if mode == "calibrated":
        f = inflation_factor(jac, r, w, point, h_inv, sigma2, block)
        cov = f * cov
    cov = 0.5 * (cov + cov.T)
    return cov, sigma2, f
