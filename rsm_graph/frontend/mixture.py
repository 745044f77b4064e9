"""Gaussian + uniform mixture over residual magnitudes, fitted by EM (the 'em' kernel).

Inliers: zero-mean isotropic Gaussian with variance σ² in the row dimension d (1 for point-to-line,
2 for point-to-point); outliers: uniform over the gate (a segment of length 2g for d = 1, a disc of
radius g for d = 2). The responsibility of the inlier component is the IRLS weight.
"""
from __future__ import annotations

import numpy as np


def gaussian_density(m, sigma2, dim):
    m = np.asarray(m, dtype=float)
    dim = np.asarray(dim)
    return np.exp(-0.5 * m * m / sigma2) / (2.0 * np.pi * sigma2) ** (dim / 2.0)


def uniform_density(gate, dim):
    dim = np.asarray(dim)
    return np.where(dim == 1, 1.0 / (2.0 * gate), 1.0 / (np.pi * gate * gate))


def responsibilities(m, dim, sigma2: float, pi: float, gate: float) -> np.ndarray:
    """γᵢ = π N(mᵢ) / (π N(mᵢ) + (1 − π) U)."""
    g = pi * gaussian_density(m, sigma2, dim)
    u = (1.0 - pi) * uniform_density(gate, dim)
    return g / (g + u)


def m_step(m, dim, gamma, sigma_floor: float):
    """σ² = Σγ m² / Σγ d and π = mean γ (kept away from 0 and 1 so EM cannot lock itself in)."""
    gamma = np.asarray(gamma, dtype=float)
    sg = float(np.sum(gamma * np.asarray(dim)))
    sigma2 = float(np.sum(gamma * np.asarray(m) ** 2) / sg) if sg > 0 else sigma_floor ** 2
    pi = float(np.clip(np.mean(gamma), 0.05, 0.999)) if gamma.size else 0.5
    return max(sigma2, sigma_floor ** 2), pi
