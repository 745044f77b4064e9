"""Residual rows and their analytic SE(2) Jacobians under right perturbation T ∘ Exp(ξ), ξ = (vx, vy, ω).

Every correspondence becomes one scalar row r = nᵀ(R p + t − q): point-to-line uses the target normal n;
point-to-point is the same with two rows n = (1, 0) and (0, 1). With T ∘ Exp(ξ) the moved point is
R (p + v + ω J p) + t to first order (J = 90° rotation), so

    ∂r/∂v = nᵀ R,    ∂r/∂ω = nᵀ R J p = nᵀ J (R p).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Rows:
    """Residual rows: which source point each row belongs to, its direction n and target point q."""
    point: np.ndarray    # (R,) source index
    normal: np.ndarray   # (R, 2)
    target: np.ndarray   # (R, 2)


def build_rows(src_idx, tgt_idx, target_points, target_normals, use_line) -> Rows:
    """One row per line-like correspondence (``use_line`` True), two rows per point-to-point one."""
    use_line = np.asarray(use_line, dtype=bool)
    if use_line.all():   # the common case: skip the point-to-point expansion entirely
        return Rows(point=src_idx, normal=target_normals[tgt_idx], target=target_points[tgt_idx])
    li, pi = src_idx[use_line], src_idx[~use_line]
    lt, pt = tgt_idx[use_line], tgt_idx[~use_line]
    n_l, n_p = len(li), len(pi)
    point = np.concatenate([li, pi, pi])
    normal = np.zeros((n_l + 2 * n_p, 2))
    normal[:n_l] = target_normals[lt]
    normal[n_l:n_l + n_p, 0] = 1.0          # the x row of each point-to-point pair
    normal[n_l + n_p:, 1] = 1.0             # and its y row
    tq = np.concatenate([target_points[lt], target_points[pt], target_points[pt]])
    return Rows(point=point, normal=normal, target=tq)


def residuals_and_jacobian(pose, source: np.ndarray, rows: Rows, moved: np.ndarray | None = None):
    """Residuals (R,) and Jacobian (R, 3) of every row at ``pose`` = (x, y, θ) (target_T_source).

    ``moved`` may pass the already transformed source R p + t (the correspondence search needs it too).
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    if moved is None:
        p = source[rows.point]
        qx = c * p[:, 0] - s * p[:, 1] + pose[0]
        qy = s * p[:, 0] + c * p[:, 1] + pose[1]
    else:
        q = moved[rows.point]
        qx, qy = q[:, 0], q[:, 1]
    nx, ny = rows.normal[:, 0], rows.normal[:, 1]
    r = nx * (qx - rows.target[:, 0]) + ny * (qy - rows.target[:, 1])
    jac = np.empty((len(r), 3))
    jac[:, 0] = c * nx + s * ny                      # nᵀ R
    jac[:, 1] = c * ny - s * nx
    # nᵀ J (R p) with J (a, b) = (−b, a), and R p = q − t
    jac[:, 2] = ny * (qx - pose[0]) - nx * (qy - pose[1])
    return r, jac


def residuals(pose, source: np.ndarray, rows: Rows) -> np.ndarray:
    return residuals_and_jacobian(pose, source, rows)[0]
