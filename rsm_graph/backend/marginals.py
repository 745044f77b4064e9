"""Marginal covariances of the keyframe poses of a solved pose graph (from GTSAM's Bayes tree).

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
    """The marginals of a pose graph linearised at ``poses`` (N, 3, sorted key order): every node's
    covariance and the joint covariance of the two nodes of every edge (:class:`CliqueJoints`; the same
    figures as GTSAM's ``Marginals``).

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
        # the linear system and its Bayes tree as gtsam.Marginals builds them (default COLAMD ordering,
        # Cholesky where it applies); raises here when the system is indeterminant
        self.linear = self.fg.linearize(self.values)
        self._joints = CliqueJoints(self.linear.eliminateMultifrontal(), self.keys)
        self._covariances: dict = {}

    def covariances(self, frame: str = "world") -> np.ndarray:
        """(N, 3, 3) marginal covariance of every node, in the body tangent space or along the world axes."""
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        if frame not in self._covariances:
            self._covariances[frame] = self._compute(frame)
        return self._covariances[frame]

    def _compute(self, frame: str) -> np.ndarray:
        body = np.array([self._joints.joint((k,)) for k in self.keys], dtype=float).reshape(-1, 3, 3)
        body = 0.5 * (body + np.transpose(body, (0, 2, 1)))
        return body if frame == "body" else to_world(body, self.poses)

    def joint(self, i: int, j: int) -> np.ndarray:
        """(6, 6) joint marginal covariance of nodes ``i`` and ``j`` ((x, y, θ) of i, then of j; body tangent
        spaces), for two nodes that share a factor (or any two whose cliques hold both)."""
        return self._joints.joint((i, j))

    def residual(self, factor: int) -> tuple[float, float, float | None]:
        """(χ², leverage, standardised χ²) of the between factor ``factor`` (index into the factor graph:
        0 is the gauge prior, edge n is n + 1) at the linearisation point.

        χ² = ẽᵀẽ is the whitened error against the edge's own covariance. At a least-squares optimum the
        edge's residual is smaller than its noise, because the edge pulled its own poses: the whitened
        residual's covariance is I − A Σ Aᵀ (A the factor's whitened Jacobian, Σ the joint marginal of its
        two poses), the leverage tr(A Σ Aᵀ) ∈ [0, 3] how much of it the edge explains itself. The
        standardised χ² = ẽᵀ (I − A Σ Aᵀ)⁻¹ ẽ is χ²(3) for honest covariances (None where I − A Σ Aᵀ is
        singular: a dangling edge)."""
        f = self.linear.at(factor)
        a, b = f.jacobian()
        i, j = f.keys()
        h = a @ self.joint(i, j) @ a.T
        c = np.eye(3) - 0.5 * (h + h.T)
        chi2 = float(b @ b)
        std = float(b @ np.linalg.solve(c, b)) if np.linalg.eigvalsh(c)[0] > SINGULAR else None
        return chi2, float(np.trace(h)), std


class CliqueJoints:
    """The joint covariance of every clique of a Gaussian Bayes tree (its frontal and separator variables),
    recovered top-down from the root, and any marginal read from them.

    A clique is the conditional p(F | S) ∝ exp(−½‖R F + T S − d‖²): F = R⁻¹(d − T S) + R⁻¹w, w ~ N(0, I).
    Given the separator's joint covariance Σ_SS, which the parent clique holds (the separator lies within
    the parent's frontal and separator variables), the clique's joint is
    Σ_FS = −G Σ_SS and Σ_FF = R⁻¹R⁻ᵀ + G Σ_SS Gᵀ with G = R⁻¹T. One small dense step per clique gives the
    marginal of every node and the joint of every pair that shares a factor (both lie in the clique of the
    one eliminated first), in time linear in the number of cliques; GTSAM's pairwise
    ``jointMarginalCovariance`` instead eliminates the path between the two cliques anew for every pair.
    Variables are 3-dimensional (Pose2)."""

    def __init__(self, tree, keys):
        cliques, parent, depth = {}, {}, {}
        for k in keys:
            c = tree[k]
            cliques.setdefault(c.conditional().firstFrontalKey(), c)
        for f in cliques:
            path = []
            while f not in depth:
                c = cliques[f]
                if c.isRoot():
                    depth[f] = 0
                    break
                parent[f] = c.parent().conditional().firstFrontalKey()
                path.append(f)
                f = parent[f]
            for n, q in enumerate(reversed(path), start=depth[f] + 1):
                depth[q] = n
        #: first frontal key → ({key: its three rows}, the clique's joint covariance)
        self._cliques: dict = {}
        self._home: dict = {}  # key → the clique where it is frontal
        for f in sorted(cliques, key=depth.get):
            cond = cliques[f].conditional()
            keys, nf = list(cond.keys()), len(cond.R()) // 3
            self._cliques[f] = self._recover(cond, keys, nf, self._cliques.get(parent.get(f)))
            self._home.update((k, f) for k in keys[:nf])

    @staticmethod
    def _recover(cond, keys, nf, parent):
        r = cond.R()
        r_inv = np.linalg.inv(r)  # a small block: scipy's solve_triangular would cost more in per-call overhead
        ff = r_inv @ r_inv.T
        if len(keys) > nf:
            rows, cov = parent
            idx = np.concatenate([rows[k] for k in keys[nf:]])
            ss = cov[np.ix_(idx, idx)]
            g = r_inv @ cond.S()
            fs = -g @ ss
            ff = ff - fs @ g.T
            ff = np.block([[ff, fs], [fs.T, ss]])
        return {k: np.arange(3 * n, 3 * n + 3) for n, k in enumerate(keys)}, ff

    def joint(self, keys) -> np.ndarray:
        """The (3m, 3m) joint covariance of ``keys`` (m of them), from the first of their cliques that holds
        them all; KeyError when none does."""
        for k in keys:
            rows, cov = self._cliques[self._home[k]]
            if all(q in rows for q in keys):
                idx = np.concatenate([rows[q] for q in keys])
                return cov[np.ix_(idx, idx)]
        raise KeyError(f"no clique holds all of {tuple(keys)}")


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
