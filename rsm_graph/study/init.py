"""Initial estimates for pose graphs: compose measurements along a spanning tree.

The tree is grown by a 0-1 breadth-first search from the lowest id in which odometry edges (|i − j| = 1)
cost 0 and loop closures cost 1, so every pose is reached with the fewest loop closures on its path. On a
graph with a full odometry chain this is exactly dead reckoning, which no wrong loop closure can corrupt;
loop closures are used only to bridge gaps in the chain (e.g. edges-only files with missing odometry).
"""
from __future__ import annotations

from collections import deque

import numpy as np

from .. import se2
from ..errors import RsmError


def spanning_tree_poses(graph) -> tuple[list[int], np.ndarray]:
    """(ids sorted, poses (N,3)) composed along the odometry-first spanning tree; the root sits at 0."""
    ids = graph.node_ids()
    if not ids:
        raise RsmError(f"{graph.source or 'graph'}: has no poses")
    index = {v: k for k, v in enumerate(ids)}
    adj: list[list[tuple[int, int, bool]]] = [[] for _ in ids]  # (neighbour, edge index, forward)
    for k, e in enumerate(graph.edges):
        a, b = index[e.i], index[e.j]
        adj[a].append((b, k, True))
        adj[b].append((a, k, False))
    cost = np.full(len(ids), np.iinfo(np.int64).max)
    parent = [(-1, -1, True)] * len(ids)
    poses = np.zeros((len(ids), 3))
    cost[0] = 0
    queue = deque([0])
    settled = np.zeros(len(ids), dtype=bool)
    while queue:
        a = queue.popleft()
        if settled[a]:
            continue
        settled[a] = True
        if a != 0:
            p, k, fwd = parent[a]
            z = graph.edges[k].measurement
            poses[a] = se2.compose(poses[p], z if fwd else se2.inverse(z))
        for b, k, fwd in adj[a]:
            w = 0 if abs(ids[a] - ids[b]) == 1 else 1
            if not settled[b] and cost[a] + w < cost[b]:
                cost[b] = cost[a] + w
                parent[b] = (a, k, fwd)
                if w == 0:
                    queue.appendleft(b)
                else:
                    queue.append(b)
    if not settled.all():
        missing = [ids[k] for k in np.nonzero(~settled)[0][:5]]
        raise RsmError(f"{graph.source or 'graph'}: is not connected; no path from vertex {ids[0]} to "
                       f"vertex {missing[0]} ({int((~settled).sum())} poses unreachable)")
    return ids, poses
