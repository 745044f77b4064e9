"""The pose graph (:mod:`rsm_graph.graph`) as GTSAM factors, and back: factor graph and initial values
from the graph, poses from GTSAM Values, the whitened χ² of an edge at given poses."""
from __future__ import annotations

import weakref

import numpy as np

from ..graph import Edge, PoseGraph
from . import noise

# each edge's GTSAM Gaussian noise model, built (and checked) once: the pipeline re-optimises the growing
# graph many times, and building every model again dominated the graph construction
_GAUSSIANS: "weakref.WeakKeyDictionary[Edge, object]" = weakref.WeakKeyDictionary()


def gaussian(edge: Edge):
    """The edge's ``noiseModel.Gaussian`` from its covariance (cached per edge)."""
    model = _GAUSSIANS.get(edge)
    if model is None:
        model = _GAUSSIANS[edge] = noise.gaussian(edge.covariance)
    return model


def to_gtsam(graph: PoseGraph, kernel: str = "none", constant: float | None = None,
             robust_kinds: tuple[str, ...] = ("match", "loop"), prior_sigma: float = 1e-6):
    """(NonlinearFactorGraph, Values, kinds) with factor k's kind in ``kinds[k]`` ("prior" first).

    The first node is anchored by a tight prior (the gauge); ``robust_kinds`` edges get the kernel.
    """
    import gtsam

    fg = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    kinds = []
    keys = sorted(graph.nodes)
    if not keys:
        raise ValueError("the pose graph has no nodes")
    for k in keys:
        p = graph.nodes[k]
        values.insert(k, gtsam.Pose2(*p))
    prior = gtsam.noiseModel.Isotropic.Sigma(3, prior_sigma)
    fg.add(gtsam.PriorFactorPose2(keys[0], gtsam.Pose2(*graph.nodes[keys[0]]), prior))
    kinds.append("prior")
    for e in graph.edges:
        model = gaussian(e)
        if e.kind in robust_kinds:
            model = noise.robust(model, kernel, constant)
        fg.add(gtsam.BetweenFactorPose2(e.i, e.j, gtsam.Pose2(*e.measurement), model))
        kinds.append(e.kind)
    return fg, values, kinds


def values_to_array(values, keys=None) -> np.ndarray:
    """(len(keys), 3) poses from GTSAM Values; without ``keys`` every pose in key order."""
    if keys is None:
        import gtsam

        return np.asarray(gtsam.utilities.extractPose2(values), dtype=float).reshape(-1, 3)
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
