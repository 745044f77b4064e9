"""The 2D pose graph: the one model the pipeline builds, the g2o / TORO / iSAM readers return, the g2o
writer writes and the kernel study optimises. Plain NumPy data; :mod:`.backend.graph` turns it into GTSAM
factors on demand.

Nodes are poses (x, y, θ) by integer id (the pipeline's keyframes are poses of the *laser* frame in the
world). An edge (i, j) carries the measurement ``i_T_j`` (pose of node j seen from node i), which becomes
exactly ``BetweenFactorPose2(i, j, i_T_j, noise)``. A scan match of source scan j against target scan i
returns ``target_T_source = i_T_j``: the target is always the factor's first key. Its uncertainty is kept
both as covariance and as information (x, y, θ order), each the inverse of the other; the one the edge was
made with is kept exactly (a scan match's covariance, a file's information matrix).

Keeping the graph as data (rather than a growing ``NonlinearFactorGraph``) lets the same run be optimised
with different kernels/optimisers, be written to g2o and be reported edge by edge.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EDGE_KINDS = ("odometry", "match", "loop")


@dataclass(frozen=True, eq=False)
class Edge:
    i: int
    j: int
    measurement: np.ndarray  # (3,) i_T_j
    information: np.ndarray | None = None  # (3, 3), x, y, θ; None: the inverse of ``covariance``
    kind: str | None = None  # one of EDGE_KINDS; None: odometry between consecutive ids, else loop
    covariance: np.ndarray | None = None  # (3, 3); None: the inverse of ``information``

    def __post_init__(self):
        kind = self.kind or ("odometry" if abs(self.i - self.j) == 1 else "loop")
        if kind not in EDGE_KINDS:
            raise ValueError(f"edge kind must be one of {EDGE_KINDS}, got {self.kind!r}")
        object.__setattr__(self, "kind", kind)
        if self.information is None and self.covariance is None:
            raise ValueError(f"edge {self.i}->{self.j}: needs a covariance or an information matrix")
        if self.information is None:
            object.__setattr__(self, "information", np.linalg.inv(self.covariance))
        elif self.covariance is None:
            object.__setattr__(self, "covariance", _inverse(self.information))


def _inverse(m) -> np.ndarray | None:
    """The inverse of a finite, invertible 3x3 matrix, else None (a reader reports bad matrices itself)."""
    m = np.asarray(m, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        return None
    try:
        return np.linalg.inv(m)
    except np.linalg.LinAlgError:
        return None


@dataclass(eq=False)
class PoseGraph:
    """Nodes (id → pose) and edges; ``fmt`` / ``source``: the file format and path a graph was read from."""

    nodes: dict = field(default_factory=dict)
    edges: list = field(default_factory=list)
    fmt: str = "g2o"
    source: str = ""

    @property
    def vertices(self) -> dict:
        """The nodes (g2o's word): empty for an edges-only file."""
        return self.nodes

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
        cov = 0.5 * (cov + cov.T)
        edge = Edge(i, j, meas, np.linalg.inv(cov), kind, cov)
        self.edges.append(edge)
        return edge

    def count(self, kind: str) -> int:
        return sum(e.kind == kind for e in self.edges)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ij (E,2) int, measurements (E,3), information (E,3,3)) for vectorised work."""
        if not self.edges:
            return np.zeros((0, 2), int), np.zeros((0, 3)), np.zeros((0, 3, 3))
        ij = np.array([(e.i, e.j) for e in self.edges], dtype=np.int64)
        return ij, np.array([e.measurement for e in self.edges]), np.array([e.information for e in self.edges])

    def node_ids(self) -> list[int]:
        """Every id that is a node or an edge endpoint, sorted."""
        ids = set(self.nodes)
        for e in self.edges:
            ids.add(e.i)
            ids.add(e.j)
        return sorted(ids)

    def odometry_mask(self) -> np.ndarray:
        """Edges between consecutive ids (|i − j| = 1) are odometry; the rest are loop closures."""
        return np.array([abs(e.i - e.j) == 1 for e in self.edges], dtype=bool)
