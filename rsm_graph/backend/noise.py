"""Noise models for between-factors: one place that turns a covariance and a kernel name into GTSAM.

Shared by the SLAM pipeline and the kernel study, so the two compare exactly the same models.
Kernel constants are in *whitened* units (residuals divided by their standard deviation), i.e. a
Huber constant of 1.345 means "quadratic out to 1.345 σ".
"""
from __future__ import annotations

import numpy as np

# Defaults giving 95 % asymptotic efficiency under Gaussian noise (Huber, Cauchy, Tukey, Welsch), and
# the usual choices for Geman-McClure and DCS (Agarwal et al. 2013: Φ = 1).
KERNEL_DEFAULTS = {
    "none": None,
    "huber": 1.345,
    "cauchy": 2.3849,
    "tukey": 4.6851,
    "geman_mcclure": 1.0,
    "welsch": 2.9846,
    "dcs": 1.0,
}
KERNELS = tuple(KERNEL_DEFAULTS)


def mestimator(kernel: str, constant: float | None = None):
    """The GTSAM mEstimator for ``kernel`` (None for 'none'/'l2')."""
    import gtsam

    kernel = "none" if kernel == "l2" else kernel
    if kernel not in KERNEL_DEFAULTS:
        raise ValueError(f"unknown kernel {kernel!r}; valid kernels: {', '.join(KERNELS)}")
    if kernel == "none":
        return None
    c = float(KERNEL_DEFAULTS[kernel] if constant is None else constant)
    m = gtsam.noiseModel.mEstimator
    return {
        "huber": m.Huber, "cauchy": m.Cauchy, "tukey": m.Tukey, "geman_mcclure": m.GemanMcClure,
        "welsch": m.Welsch, "dcs": m.DCS,
    }[kernel].Create(c)


def gaussian(covariance) -> "object":
    """``noiseModel.Gaussian.Covariance`` after checking the matrix is finite, symmetric and PD."""
    import gtsam

    cov = np.asarray(covariance, dtype=float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise ValueError(f"covariance must be a finite 3x3 matrix, got {cov!r}")
    cov = 0.5 * (cov + cov.T)
    if np.linalg.eigvalsh(cov)[0] <= 0:
        raise ValueError("covariance is not positive definite")
    return gtsam.noiseModel.Gaussian.Covariance(cov)


def from_information(information) -> "object":
    import gtsam

    info = np.asarray(information, dtype=float)
    info = 0.5 * (info + info.T)
    return gtsam.noiseModel.Gaussian.Information(info)


def robust(base, kernel: str, constant: float | None = None):
    """Wrap a Gaussian noise model in ``noiseModel.Robust`` with the named kernel (or return it bare)."""
    import gtsam

    est = mestimator(kernel, constant)
    return base if est is None else gtsam.noiseModel.Robust.Create(est, base)
