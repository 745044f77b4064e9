"""A small synthetic pose graph with known ground truth, for tests and quick demonstrations.

The robot drives ``laps`` times around a square of ``side`` steps of 1 m; odometry has Gaussian noise of
the stated information, and every pose of a lap after the first gets a loop closure to the same corner
position of the previous lap — runs of loop closures, as real revisits produce.
"""
from __future__ import annotations

import numpy as np

from .. import se2
from ..graph import Edge, PoseGraph as PoseGraph2D


def square_laps(laps: int = 3, side: int = 10, sigma_xy: float = 0.02, sigma_theta: float = 0.005,
                seed: int = 0) -> tuple[PoseGraph2D, dict]:
    """(graph with VERTEX = dead reckoning, truth {id: pose})."""
    rng = np.random.default_rng(seed)
    per_lap = 4 * side
    n = laps * per_lap + 1
    truth = np.zeros((n, 3))
    step_straight = np.array([1.0, 0.0, 0.0])
    turn = np.array([1.0, 0.0, np.pi / 2])
    for k in range(1, n):
        truth[k] = se2.compose(truth[k - 1], turn if k % side == 0 else step_straight)
    info = np.diag([1 / sigma_xy ** 2, 1 / sigma_xy ** 2, 1 / sigma_theta ** 2])
    sig = np.array([sigma_xy, sigma_xy, sigma_theta])

    def measure(a, b):
        return se2.compose(se2.between(truth[a], truth[b]), rng.normal(0, 1, 3) * sig)

    edges = [Edge(k, k + 1, measure(k, k + 1), info) for k in range(n - 1)]
    for k in range(per_lap, n):
        edges.append(Edge(k - per_lap, k, measure(k - per_lap, k), info))
    dead = np.zeros((n, 3))
    for k in range(1, n):
        dead[k] = se2.compose(dead[k - 1], edges[k - 1].measurement)
    graph = PoseGraph2D(nodes={k: dead[k] for k in range(n)}, edges=tuple(edges), source="square_laps")
    return graph, {k: truth[k] for k in range(n)}
