"""One evaluation of a scan match at a pose: correspondences, residual rows, robust weights, and the
Gauss–Newton step they give (the body of the matcher's IRLS loop, :mod:`.matcher`)."""
from __future__ import annotations

import copy
import math

import numpy as np

from .. import se2
from . import kernels, mixture
from .config import MatchConfig
from .correspondences import Correspondences, Target, find_correspondences
from .covariance import hessian
from .jacobians import build_rows, residuals_and_jacobian


class Evaluation:
    """Correspondences, residual rows and per-point robust weights at one pose."""

    def __init__(self, pose, source, target: Target, gate, cfg: MatchConfig, prior, em_state,
                 reuse: Correspondences | None = None):
        moved = se2.transform_points(pose, source)
        if reuse is None:
            corr = find_correspondences(moved, target, gate, cfg.keep_ratio)
        else:   # the pose barely moved: same pairs, re-gated (their distances moved by < reuse_distance)
            keep = reuse.distance <= gate
            corr = Correspondences(reuse.src[keep], reuse.tgt[keep], reuse.distance[keep])
        self.corr = corr
        use_line = (target.has_normal[corr.tgt] if cfg.metric == "point_to_line"
                    else np.zeros(len(corr.tgt), dtype=bool))
        self.rows = build_rows(corr.src, corr.tgt, target.points, target.normals, use_line)
        self.r, self.jac = residuals_and_jacobian(pose, source, self.rows, moved)
        self.n = n = len(source)
        self.matched = corr.src
        # per matched point: residual magnitude m and row dimension d (1 line row or 2 point rows)
        line_only = len(self.rows.point) == len(corr.src)   # then rows are in correspondence order
        if line_only:
            m, d = np.abs(self.r), 1
        else:
            m = np.sqrt(np.bincount(self.rows.point, weights=self.r * self.r, minlength=n))[corr.src]
            d = np.bincount(self.rows.point, minlength=n)[corr.src]
        self.m, self.d = m, d
        self.residuals = m / np.sqrt(d)   # per matched point and row dimension
        self.pose, self.line_only = pose, line_only
        self._weigh(cfg, prior, em_state, gate)

    def _weigh(self, cfg: MatchConfig, prior, em_state, gate) -> None:
        m, d = self.m, self.d
        if cfg.kernel == "em":
            sigma2, pi = em_state
            if sigma2 is None:   # first iteration: start EM from the robust scale
                sigma2 = kernels.mad_sigma(self.r, cfg.min_sigma) ** 2
            gamma = mixture.responsibilities(m, d, sigma2, pi, gate)
            sigma2, pi = mixture.m_step(m, d, gamma, cfg.min_sigma)
            self.em_state = (sigma2, pi)
            self.sigma = float(np.sqrt(sigma2))
            w_pt = gamma
        else:
            self.em_state = em_state
            self.sigma = (kernels.mad_sigma(self.r, cfg.min_sigma) if cfg.scale == "mad"
                          else max(cfg.sigma, cfg.min_sigma))
            c = cfg.k if cfg.k is not None else kernels.DEFAULT_K[cfg.kernel]
            w_pt = kernels.weight(cfg.kernel, m / self.sigma, c)
        if prior is not None:
            w_pt = w_pt * prior[self.matched]
        self.matched_weights = w_pt
        self.w = w_pt if self.line_only else self.point_weights[self.rows.point]
        self.cost = float(np.sum(self.w * self.r * self.r))
        self.h = None   # JᵀWJ, set by step() (the final evaluation reuses it)

    def reweighted(self, cfg: MatchConfig, prior) -> "Evaluation":
        """The same correspondences and rows weighted by ``cfg``'s kernel (not em)."""
        ev = copy.copy(self)
        ev._weigh(cfg, prior, self.em_state, None)
        return ev

    def step(self) -> np.ndarray | None:
        """Gauss–Newton increment ξ (x, y, θ), or None if the rows cannot determine one."""
        if np.count_nonzero(self.w) < 3:
            return None
        self.h = h = hessian(self.jac, self.w)
        g = self.jac.T @ (self.w * self.r)
        # a tiny Levenberg damping keeps unobservable directions (corridors) at the current value
        xi = solve3(h, g, 1e-9 * max(h[0, 0] + h[1, 1] + h[2, 2], 1e-12))
        return None if xi is None else -xi

    @property
    def point_weights(self) -> np.ndarray:
        """(N,) weight of every source point (kernel × prior; 0 without a correspondence)."""
        w = np.zeros(self.n)
        w[self.matched] = self.matched_weights
        return w


def solve3(h, g, damp: float) -> np.ndarray | None:
    """(h + damp·I)⁻¹ g for a symmetric 3x3 h by the adjugate, in scalar math: np.linalg.solve's
    per-call overhead is several times the arithmetic at this size. None if singular or not finite."""
    (a, b, c), (_, e, f), (_, _, i) = h.tolist()
    a, e, i = a + damp, e + damp, i + damp
    co_a, co_b, co_c = e * i - f * f, c * f - b * i, b * f - c * e
    det = a * co_a + b * co_b + c * co_c
    if not math.isfinite(det) or abs(det) <= 1e-300:
        return None
    g0, g1, g2 = g.tolist()
    x = (co_a * g0 + co_b * g1 + co_c * g2) / det
    y = (co_b * g0 + (a * i - c * c) * g1 + (b * c - a * f) * g2) / det
    z = (co_c * g0 + (b * c - a * f) * g1 + (a * e - b * b) * g2) / det
    xi = np.array([x, y, z])
    return xi if np.isfinite(xi).all() else None
