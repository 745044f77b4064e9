"""The pose graph of a run, kept as plain NumPy data and turned into GTSAM factors on demand.

Nodes are keyframe poses of the *laser* frame in the world (x, y, θ). An edge (i, j) carries the
measurement ``i_T_j`` (pose of node j seen from node i) and its covariance in GTSAM Pose2 order, so it
becomes exactly ``BetweenFactorPose2(i, j, i_T_j, noise)``. A scan match of source scan j against target
scan i returns ``target_T_source = i_T_j``: the target is always the factor's first key.

Keeping the graph as data (rather than a growing ``NonlinearFactorGraph``) lets the same run be
optimised with different kernels/optimisers, be written to g2o and be reported edge by edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import noise

EDGE_KINDS = ("odometry", "match", "loop")


@dataclass(frozen=True)
class Edge:
    i: int
    j: int
    measurement: np.ndarray  # (3,) i_T_j
    covariance: np.ndarray  # (3, 3), x, y, θ
    kind: str  # one of EDGE_KINDS

    def __post_init__(self):
        if self.kind not in EDGE_KINDS:
            raise ValueError(f"edge kind must be one of {EDGE_KINDS}, got {self.kind!r}")

    @cached_property
    def gaussian(self):
        """The edge's GTSAM Gaussian noise model, built (and checked) once: the pipeline re-optimises the
        growing graph many times, and building every model again dominated the graph construction."""
        return noise.gaussian(self.covariance)


@dataclass
class PoseGraph:
    """Keyframe nodes (id → initial pose) and edges; ``to_gtsam`` builds the factor graph."""

    nodes: dict[int, np.ndarray] = field(default_factory=dict)
    edges: list[Edge] = field(default_factory=list)

    def add_node(self, key: int, pose) -> None:
        pose = np.asarray(pose, dtype=float).reshape(3)
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"node {key}: non-finite pose {pose}")
        self.nodes[key] = pose

    def add_edge(self, i: int, j: int, measurement, covariance, kind: str) -> Edge:
        meas = np.asarray(measurement, dtype=float).reshape(3)
        cov = np.asarray(covariance, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(meas)) and np.all(np.isfinite(cov))):
            raise ValueError(f"edge {i}->{j}: non-finite measurement or covariance")
        if i not in self.nodes or j not in self.nodes:
            raise ValueError(f"edge {i}->{j}: unknown node")
        edge = Edge(i, j, meas, 0.5 * (cov + cov.T), kind)
        self.edges.append(edge)
        return edge

    def count(self, kind: str) -> int:
        return sum(e.kind == kind for e in self.edges)

    def to_gtsam(self, kernel: str = "none", constant: float | None = None,
                 robust_kinds: tuple[str, ...] = ("match", "loop"), prior_sigma: float = 1e-6):
        """(NonlinearFactorGraph, Values, kinds) with factor k's kind in ``kinds[k]`` ("prior" first).

        The first node is anchored by a tight prior (the gauge); ``robust_kinds`` edges get the kernel.
        """
        import gtsam

        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        kinds = []
        keys = sorted(self.nodes)
        if not keys:
            raise ValueError("the pose graph has no nodes")
        for k in keys:
            p = self.nodes[k]
            values.insert(k, gtsam.Pose2(*p))
        prior = gtsam.noiseModel.Isotropic.Sigma(3, prior_sigma)
        graph.add(gtsam.PriorFactorPose2(keys[0], gtsam.Pose2(*self.nodes[keys[0]]), prior))
        kinds.append("prior")
        for e in self.edges:
            model = e.gaussian
            if e.kind in robust_kinds:
                model = noise.robust(model, kernel, constant)
            graph.add(gtsam.BetweenFactorPose2(e.i, e.j, gtsam.Pose2(*e.measurement), model))
            kinds.append(e.kind)
        return graph, values, kinds


def values_to_array(values, keys) -> np.ndarray:
    """(len(keys), 3) poses from GTSAM Values."""
    out = np.empty((len(keys), 3))
    for n, k in enumerate(keys):
        p = values.atPose2(k)
        out[n] = (p.x(), p.y(), p.theta())
    return out


def whitened_chi2(edge: Edge, pose_i, pose_j) -> float:
    """Squared Mahalanobis norm of the edge's error at the given node poses.

    The error is Log(measurement⁻¹ ∘ (pose_i⁻¹ ∘ pose_j)), as in GTSAM's BetweenFactor.
    """
    from .. import chi2, se2

    return chi2.mahalanobis2(edge.measurement, se2.between(pose_i, pose_j), edge.covariance)
