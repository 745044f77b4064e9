"""Marginal covariances of the keyframe poses of a solved pose graph (GTSAM ``Marginals``).

The graph is linearised at the given (optimised) poses with every edge's own Gaussian noise model and no
robust kernel: the kernel's job is to bound gross errors while solving, and the edges left in the final
graph are the ones judged inliers, so their covariances are what the estimate's uncertainty is made of
(the kernel's reweighting at the optimum would instead inflate every edge by its weight at the residual
it happens to have). The first keyframe is the gauge (fixed by the tight prior of
:func:`.graph.to_gtsam`), so every covariance is relative to it: the first one is ~0.

Frames. GTSAM's marginal of a Pose2 is in its *body* tangent space: T = T̂ ∘ Exp(ξ), ξ ~ N(0, Σ_body),
(x, y, θ) order (the convention of the edges, :mod:`rsm_graph.se2`). :func:`to_world` turns it into the
covariance of (x, y, θ) along the *world* axes, to first order: the position error is R(θ̂) ξ_xy, the
heading error ξ_θ, i.e. Σ_world = J Σ_body Jᵀ with J = diag(R(θ̂), 1).
"""
from __future__ import annotations

import numpy as np

from ..graph import PoseGraph
from .graph import to_gtsam

FRAMES = ("body", "world")


#: below this smallest eigenvalue the whitened residual covariance I − A Σ Aᵀ counts as singular: the edge
#: alone determines some direction of its poses, its residual there is zero by construction
SINGULAR = 1e-6


class GraphMarginals:
    """GTSAM ``Marginals`` of a pose graph linearised at ``poses`` (N, 3, sorted key order).

    ``kernel``: the robust kernel to linearise with ("none": plain Gaussian edges, the default; another
    kernel gives the covariance GTSAM reports for the robust problem, a comparison baseline).
    Raises ``RuntimeError`` from GTSAM if the linear system is indeterminant."""

    def __init__(self, graph: PoseGraph, poses, kernel: str = "none", kernel_constant: float | None = None):
        import gtsam

        self.keys = sorted(graph.nodes)
        self.poses = np.asarray(poses, dtype=float).reshape(len(self.keys), 3)
        self.fg, self.values, _ = to_gtsam(graph, kernel, kernel_constant, ("match", "odometry", "loop"))
        for k, p in zip(self.keys, self.poses):
            self.values.update(k, gtsam.Pose2(*p))
        self.marginals = gtsam.Marginals(self.fg, self.values)
        self._covariances: dict = {}

    def covariances(self, frame: str = "world") -> np.ndarray:
        """(N, 3, 3) marginal covariance of every node, in the body tangent space or along the world axes."""
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        if frame not in self._covariances:
            self._covariances[frame] = self._compute(frame)
        return self._covariances[frame]

    def _compute(self, frame: str) -> np.ndarray:
        body = np.array([self.marginals.marginalCovariance(k) for k in self.keys], dtype=float).reshape(-1, 3, 3)
        body = 0.5 * (body + np.transpose(body, (0, 2, 1)))
        return body if frame == "body" else to_world(body, self.poses)

    def residual(self, factor: int) -> tuple[float, float, float | None]:
        """(χ², leverage, standardised χ²) of the between factor ``factor`` (index into the factor graph:
        0 is the gauge prior, edge n is n + 1) at the linearisation point.

        χ² = ẽᵀẽ is the whitened error against the edge's own covariance. At a least-squares optimum the
        edge's residual is smaller than its noise, because the edge pulled its own poses: the whitened
        residual's covariance is I − A Σ Aᵀ (A the factor's whitened Jacobian, Σ the joint marginal of its
        two poses), the leverage tr(A Σ Aᵀ) ∈ [0, 3] how much of it the edge explains itself. The
        standardised χ² = ẽᵀ (I − A Σ Aᵀ)⁻¹ ẽ is χ²(3) for honest covariances (None where I − A Σ Aᵀ is
        singular: a dangling edge)."""
        import gtsam

        f = self.fg.at(factor)
        a, b = f.linearize(self.values).jacobian()
        i, j = f.keys()
        joint = self.marginals.jointMarginalCovariance(gtsam.KeyVector([i, j]))
        sigma = np.block([[joint.at(i, i), joint.at(i, j)], [joint.at(j, i), joint.at(j, j)]])
        h = a @ sigma @ a.T
        c = np.eye(3) - 0.5 * (h + h.T)
        chi2 = float(b @ b)
        std = float(b @ np.linalg.solve(c, b)) if np.linalg.eigvalsh(c)[0] > SINGULAR else None
        return chi2, float(np.trace(h)), std


def keyframe_covariances(graph: PoseGraph, poses: np.ndarray, frame: str = "world",
                         kernel: str = "none", kernel_constant: float | None = None) -> np.ndarray:
    """(N, 3, 3) marginal covariances of the graph's nodes (sorted key order) at ``poses`` (N, 3)
    (:class:`GraphMarginals`)."""
    return GraphMarginals(graph, poses, kernel, kernel_constant).covariances(frame)


def to_world(body: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Body-tangent covariances (N, 3, 3) at ``poses`` (N, 3) → covariances along the world axes."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    jac = np.zeros((len(poses), 3, 3))
    jac[:, 0, 0], jac[:, 0, 1], jac[:, 1, 0], jac[:, 1, 1], jac[:, 2, 2] = c, -s, s, c, 1.0
    return np.einsum("nij,njk,nlk->nil", jac, np.asarray(body, dtype=float), jac)


def nees(estimate: np.ndarray, truth: np.ndarray, body_covariances: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared per pose: eᵀ Σ⁻¹ e with e = Log(T̂⁻¹ ∘ T) in the body tangent
    space, for the estimates T̂, the true poses T (both (N, 3), in the same gauge) and the body-frame
    covariances. A consistent estimator gives χ²(3) values (mean 3)."""
    from .. import se2

    err = se2.log(se2.between(np.asarray(estimate, float), np.asarray(truth, float)))
    return np.einsum("ni,ni->n", err, np.linalg.solve(body_covariances, err[..., None])[..., 0])
