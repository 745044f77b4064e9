"""A pose graph with its odometry chains folded into single edges, for fast loop-closure verification.

Between two consecutive *key* vertices (the endpoints of loop closures, the first and last pose, and the
ends of any break in the odometry chain) the poses are connected by odometry alone, so they can be
marginalised out exactly to first order: the chain u → v becomes one edge with measurement D(u)⁻¹ D(v)
(dead reckoning) and the covariance of the composed steps (propagated with the SE(2) adjoint). A graph of
11 000 poses and 200 loop closures shrinks to ~400 poses, on which a least-squares solve takes
milliseconds; :meth:`ReducedGraph.expand` puts the folded poses back as the conditional mean of each chain
given its two ends (a Brownian bridge in the frame of the chain's start).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import se2


@dataclass(frozen=True)
class ReducedGraph:
    ids: np.ndarray         # (N,) all vertex ids, sorted
    dead: np.ndarray        # (N, 3) dead reckoning (spanning-tree poses) of all vertices
    key: np.ndarray         # (K,) positions into ids of the key vertices, increasing
    ij: np.ndarray          # (M, 2) vertex ids of the reduced edges
    z: np.ndarray           # (M, 3) measurements
    info: np.ndarray        # (M, 3, 3) information
    inlier: np.ndarray      # (M,) bool: folded odometry (known inlier); False: an original edge kept as is
    edge_index: np.ndarray  # (M,) index into graph.edges of a kept edge, −1 for a folded chain
    seg_start: np.ndarray   # (N,) position of the key vertex that starts each vertex's chain
    seg_end: np.ndarray     # (N,) position of the key vertex that ends it
    S: np.ndarray           # (N, 3, 3) covariance of the chain from its start to each vertex (start frame)

    @property
    def key_ids(self) -> np.ndarray:
        return self.ids[self.key]

    def factor_graph(self, lc_edges, kernel: str = "none", constant=None, anchor_pose=None):
        """GTSAM graph: prior on the first key vertex, folded odometry, and the kept edges listed in
        ``lc_edges`` (positions into the reduced edges) with the given kernel."""
        import gtsam

        from ..backend import noise

        fg = gtsam.NonlinearFactorGraph()
        first = int(self.ids[self.key[0]])
        pose = self.dead[self.key[0]] if anchor_pose is None else anchor_pose
        fg.add(gtsam.PriorFactorPose2(first, se2.to_pose2(pose), gtsam.noiseModel.Isotropic.Sigma(3, 1e-6)))
        cache = self.__dict__.setdefault("_models", {})
        for k in np.concatenate([np.nonzero(self.inlier)[0], np.asarray(lc_edges, dtype=int)]):
            robust = not self.inlier[k]
            key = (int(k), kernel if robust else "none", constant if robust else None)
            model = cache.get(key)
            if model is None:
                model = noise.from_information(self.info[k])
                if robust:
                    model = noise.robust(model, kernel, constant)
                cache[key] = model
            fg.add(gtsam.BetweenFactorPose2(int(self.ij[k, 0]), int(self.ij[k, 1]), self._pose2(k), model))
        return fg

    def _pose2(self, k: int):
        cache = self.__dict__.setdefault("_poses", {})
        p = cache.get(k)
        if p is None:
            p = cache[k] = se2.to_pose2(self.z[k])
        return p

    def residual2(self, key_poses: np.ndarray, edges) -> np.ndarray:
        """Squared whitened residual of the given reduced edges at key-vertex poses (K, 3)."""
        edges = np.asarray(edges, dtype=int)
        pos = np.searchsorted(self.key_ids, self.ij[edges])
        pred = se2.between(key_poses[pos[:, 0]], key_poses[pos[:, 1]])
        e = se2.log(se2.between(self.z[edges], pred))
        return np.einsum("ni,nij,nj->n", e, self.info[edges], e)

    def expand(self, key_poses: np.ndarray) -> np.ndarray:
        """(N, 3) poses of all vertices: key poses as given, chain poses as the bridge between them."""
        out = np.empty((len(self.ids), 3))
        at_key = np.zeros(len(self.ids), dtype=bool)
        at_key[self.key] = True
        out[self.key] = key_poses
        inner = np.nonzero(~at_key)[0]
        if not len(inner):
            return out
        u, v = self.seg_start[inner], self.seg_end[inner]
        ku, kv = np.searchsorted(self.key, u), np.searchsorted(self.key, v)
        Xu, Xv = key_poses[ku], key_poses[kv]
        Z = se2.between(self.dead[u], self.dead[v])
        D = se2.between(self.dead[u], self.dead[inner])
        rho = se2.log(se2.compose(se2.between(Xu, Xv), se2.inverse(Z)))
        gain = self.S[inner] @ np.linalg.inv(self.S[v])
        zeta = np.einsum("nij,nj->ni", gain, rho)
        out[inner] = se2.compose(se2.compose(Xu, se2.exp(zeta)), D)
        return out


# A folded chain can be cut where its accumulated heading variance reaches ``max_heading_variance`` (the
# first-order covariance of a composed chain is off by O(σθ²)). By default it is not cut: the folded graph
# only decides which loop closures to keep (and the scale of gnc-tls-auto's threshold); the verified
# method's answer is then polished on the full graph, and cuts every few poses (graphs whose every
# odometry step is uncertain in heading, e.g. M3500) would leave nothing folded.
MAX_HEADING_VARIANCE = float("inf")


def reduce_graph(graph, dead_reckoning, max_heading_variance: float = MAX_HEADING_VARIANCE) -> ReducedGraph:
    """Fold every odometry chain of ``graph`` (unique edges between consecutive ids) into one edge."""
    ids, dead = dead_reckoning
    ids = np.asarray(ids)
    n = len(ids)
    ij, z, info = graph.arrays()
    pos = np.searchsorted(ids, ij)
    lo = pos.min(axis=1)
    step = (np.abs(pos[:, 0] - pos[:, 1]) == 1) & (np.abs(ij[:, 0] - ij[:, 1]) == 1)
    per_step = np.bincount(lo[step], minlength=n)
    chain = step & (per_step[lo] == 1)
    key = np.zeros(n, dtype=bool)
    key[[0, n - 1]] = True
    key[pos[~chain].ravel()] = True
    has_step = np.zeros(max(n - 1, 0), dtype=bool)
    has_step[lo[chain]] = True
    key[:-1] |= ~has_step
    key[1:] |= ~has_step
    # covariance of each chain step, oriented forwards (k → k+1)
    Q = np.zeros((n, 3, 3))                     # Q[k+1]: step k → k+1
    c = np.nonzero(chain)[0]
    cov = np.linalg.inv(info[c])
    back = pos[c, 0] > pos[c, 1]
    cov[back] = se2.transport(z[c][back], cov[back])
    Q[lo[c] + 1] = cov
    keys = np.nonzero(key)[0]
    start = keys[np.searchsorted(keys, np.arange(n), side="right") - 1]
    heading = np.cumsum(Q[:, 2, 2])
    level = np.floor((heading - heading[start]) / max_heading_variance)
    key[1:] |= level[1:] != level[:-1]
    keys = np.nonzero(key)[0]
    start = keys[np.searchsorted(keys, np.arange(n), side="right") - 1]
    end = keys[np.minimum(np.searchsorted(keys, np.arange(n), side="left"), len(keys) - 1)]
    D = se2.between(dead[start], dead)
    C = se2.transport(D, Q)
    C[key] = 0.0
    S = np.cumsum(C, axis=0)
    S = S - S[start]                              # cumulative within each chain, zero at its start
    # folded edges: consecutive key vertices joined by chain steps
    ka, kb = keys[:-1], keys[1:]
    folded = (kb - ka >= 1) & np.array([has_step[a:b].all() for a, b in zip(ka, kb)], dtype=bool)
    ka, kb = ka[folded], kb[folded]
    Zf = se2.between(dead[ka], dead[kb])
    # S at kb must include its own last step: C[kb] was zeroed (kb is a key vertex), add it back
    last = se2.transport(se2.between(dead[ka], dead[kb]), Q[kb])
    Sv = S[np.maximum(kb - 1, 0)] + last
    Sv[kb - 1 == ka] = last[kb - 1 == ka]
    Ainv = se2.adjoint(se2.inverse(Zf))
    cov_f = Ainv @ Sv @ np.transpose(Ainv, (0, 2, 1))
    Sfull = S.copy()
    Sfull[kb] = Sv                                # S of the chain ending at kb, used by expand()
    kept = np.nonzero(~chain)[0]
    is_odo_kept = np.abs(ij[kept, 0] - ij[kept, 1]) == 1
    return ReducedGraph(
        ids=ids, dead=dead, key=keys,
        ij=np.concatenate([np.stack([ids[ka], ids[kb]], axis=1), ij[kept]]).astype(np.int64),
        z=np.concatenate([Zf, z[kept]]), info=np.concatenate([np.linalg.inv(cov_f), info[kept]]),
        inlier=np.concatenate([np.ones(len(ka), dtype=bool), is_odo_kept]),
        edge_index=np.concatenate([np.full(len(ka), -1), kept]),
        seg_start=start, seg_end=end, S=Sfull)
