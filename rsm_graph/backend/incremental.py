"""Incremental re-optimisation of the growing pose graph with GTSAM's iSAM2, for the solves while the scans
come in (the loop closer's re-optimisations).

A batch solve of the whole graph at every re-optimisation costs O(graph) each time, so the run's total grows
with the square of its length. iSAM2 keeps the factorisation between calls: each call adds only the nodes
and edges that are new since the previous one and re-eliminates the part of the Bayes tree they touch.

The robust kernels are graduated as in the batch solve (:class:`~.optimize.BackendConfig.graduated`), but
only on the factors being added: they enter with the kernel constant ×100, are replaced by ×10, then by the
configured constant, each step followed by relinearisation passes until converged. A loop closure after long drift starts
far from the estimate, where the narrow kernel gives it almost no weight; the wide steps pull the graph into
its basin first. Factors already in the system keep their configured kernel.

The graph's edges must only be appended to between calls (the loop closer removes edges only after the last
scan, in its final batch solve).
"""
from __future__ import annotations

import numpy as np

from ..graph import PoseGraph
from .graph import gaussian, values_to_array
from .noise import KERNEL_DEFAULTS, robust
from .optimize import BackendConfig, BackendError, _is_indeterminant

#: at most this many relinearisation passes after each graduated step; a pass is one step on the variables
#: whose linear delta exceeds the threshold, and the passes stop when it relinearises none (converged)
MAX_PASSES = 30
RELINEARIZE_THRESHOLD = 1e-3  # rad / m of the linear delta
#: edge kinds that keep the kernel here. A sequential edge's kernel would stay at its narrowest once the edge
#: is in the system, where the incremental solve can settle by giving up a scan match or odometry step (a
#: lower robust cost, a torn trajectory) that the batch solve's graduated steps over every edge avoid;
#: sequential edges are Gaussian here, and the final batch solve applies the configured kernels to them.
ROBUST_KINDS = ("loop",)


class IncrementalSolver:
    """iSAM2 over a :class:`PoseGraph` that only grows; :meth:`update` → (keys, poses) of every node."""

    def __init__(self, config: BackendConfig, prior_sigma: float = 1e-6):
        import gtsam

        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
        params.relinearizeSkip = 1
        # trust-region steps (as the batch LM takes): plain Gauss–Newton steps with redescending kernels
        # can jump past the basin the graduated steps led to
        params.setOptimizationParams(gtsam.ISAM2DoglegParams())
        self._isam = gtsam.ISAM2(params)
        self.cfg, self.prior_sigma = config, prior_sigma
        self._keys: list[int] = []   # nodes in the system, in the order they were added
        self._known: set[int] = set()
        self._edges = 0              # graph.edges[:_edges] are in the system
        self.updates = 0

    def _scales(self) -> tuple[float, ...]:
        c = self.cfg
        return (100.0, 10.0, 1.0) if c.graduated and c.kernel != "none" else (1.0,)

    def _factors(self, graph: PoseGraph, edges, scale: float, anchor):
        import gtsam

        fg = gtsam.NonlinearFactorGraph()
        if anchor is not None:
            k, p = anchor
            fg.add(gtsam.PriorFactorPose2(k, gtsam.Pose2(*p), gtsam.noiseModel.Isotropic.Sigma(3, self.prior_sigma)))
        c = self.cfg
        constant = KERNEL_DEFAULTS[c.kernel] if c.kernel_constant is None else c.kernel_constant
        for e in edges:
            model = gaussian(e)
            if e.kind in c.robust_edges and e.kind in ROBUST_KINDS:
                model = robust(model, c.kernel, None if constant is None else constant * scale)
            fg.add(gtsam.BetweenFactorPose2(e.i, e.j, gtsam.Pose2(*e.measurement), model))
        return fg

    def update(self, graph: PoseGraph) -> tuple[tuple[int, ...], np.ndarray]:
        """Add what is new in ``graph`` (nodes start at their current poses), solve, return every pose."""
        import gtsam

        new_keys = sorted(k for k in graph.nodes if k not in self._known)
        values = gtsam.Values()
        for k in new_keys:
            values.insert(k, gtsam.Pose2(*graph.nodes[k]))
        anchor = None if self._keys else (new_keys[0], graph.nodes[new_keys[0]])
        edges = graph.edges[self._edges:]
        try:
            previous: list[int] = []
            for n, scale in enumerate(self._scales()):
                fg = self._factors(graph, edges, scale, anchor if n == 0 else None)
                result = self._isam.update(fg, values if n == 0 else gtsam.Values(), previous)
                added = list(result.getNewFactorsIndices())
                # the prior stays; only the edges are swapped for the next (narrower) step
                previous = added[1:] if (n == 0 and anchor is not None) else added
                self.updates += 1
                for _ in range(MAX_PASSES):
                    self.updates += 1
                    if self._isam.update().getVariablesRelinearized() == 0:
                        break
            estimate = self._isam.calculateEstimate()
        except RuntimeError as exc:
            if _is_indeterminant(exc):
                raise BackendError("the pose graph is under-constrained (GTSAM iSAM2: indeterminant linear "
                                   "system)") from None
            raise
        self._keys += new_keys
        self._known.update(new_keys)
        self._edges = len(graph.edges)
        keys = tuple(sorted(self._known))
        return keys, values_to_array(estimate, keys)
