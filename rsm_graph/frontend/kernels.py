"""Robust M-estimator kernels on normalised residuals s = r / sigma, and the MAD scale.

Each kernel gives rho(s) (the loss), psi(s) = rho'(s) (the influence) and the IRLS weight
w(s) = psi(s)/s, with the tuning constant c in units of sigma. The defaults are the classic 95 %-efficiency
constants under Gaussian noise, the same family GTSAM's mEstimators use (there in whitened units).
"""
from __future__ import annotations

import numpy as np

DEFAULT_K = {"l2": 1.0, "huber": 1.345, "tukey": 4.685, "cauchy": 2.385, "geman_mcclure": 2.0, "em": 1.0}
MAD_TO_SIGMA = 1.482602218505602  # 1 / Phi^-1(3/4): makes the MAD a consistent sigma for Gaussians


def rho(kernel: str, s, c: float):
    s = np.abs(np.asarray(s, dtype=float))
    if kernel == "l2":
        return 0.5 * s * s
    if kernel == "huber":
        return np.where(s <= c, 0.5 * s * s, c * s - 0.5 * c * c)
    if kernel == "tukey":
        u = np.minimum(s / c, 1.0)
        return (c * c / 6.0) * (1.0 - (1.0 - u * u) ** 3)
    if kernel == "cauchy":
        return 0.5 * c * c * np.log1p((s / c) ** 2)
    if kernel == "geman_mcclure":
        return 0.5 * c * c * s * s / (c * c + s * s)
    raise ValueError(f"unknown kernel {kernel!r}")


def psi(kernel: str, s, c: float):
    s = np.asarray(s, dtype=float)
    return s * weight(kernel, s, c)


def dpsi(kernel: str, s, c: float):
    """psi'(s), the curvature of rho: the M-estimator's Hessian weight (negative where a redescending
    kernel rejects, which is why IRLS iterates with w = psi/s instead)."""
    a = np.abs(np.asarray(s, dtype=float))
    if kernel == "l2":
        return np.ones_like(a)
    if kernel == "huber":
        return np.where(a <= c, 1.0, 0.0)
    if kernel == "tukey":
        u2 = (a / c) ** 2
        return np.where(a < c, (1.0 - u2) * (1.0 - 5.0 * u2), 0.0)
    if kernel == "cauchy":
        u2 = (a / c) ** 2
        return (1.0 - u2) / (1.0 + u2) ** 2
    if kernel == "geman_mcclure":
        return c ** 4 * (c * c - 3.0 * a * a) / (c * c + a * a) ** 3
    raise ValueError(f"unknown kernel {kernel!r}")


def weight(kernel: str, s, c: float):
    """IRLS weight psi(s)/s, finite at s = 0 (its limit there)."""
    a = np.abs(np.asarray(s, dtype=float))
    if kernel == "l2":
        return np.ones_like(a)
    if kernel == "huber":
        return np.where(a <= c, 1.0, c / np.maximum(a, c))
    if kernel == "tukey":
        return np.where(a < c, (1.0 - (a / c) ** 2) ** 2, 0.0)
    if kernel == "cauchy":
        return 1.0 / (1.0 + (a / c) ** 2)
    if kernel == "geman_mcclure":
        return c ** 4 / (c * c + a * a) ** 2
    raise ValueError(f"unknown kernel {kernel!r}")


def mad_sigma(residuals, floor: float = 0.0) -> float:
    """Robust sigma of residuals that are centred on zero at the solution: 1.4826 median |r|.

    Using |r| rather than |r - median r| matters for ICP: a biased median is itself a sign of
    misalignment, and centring would hide it and shrink the gate around a wrong solution.
    """
    r = np.abs(np.asarray(residuals, dtype=float))
    if r.size == 0:
        return float(floor)
    k = r.size // 2
    part = np.partition(r, k - 1 if r.size % 2 == 0 else k)   # median without np.median's overhead
    med = part[k] if r.size % 2 else 0.5 * (part[k - 1] + np.min(part[k:]))
    return max(float(MAD_TO_SIGMA * med), float(floor))
