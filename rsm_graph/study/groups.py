"""Loop-closure groups: loop closures that agree with each other over short odometry segments.

Real revisits produce runs of loop closures along a stretch of the trajectory, and so does perceptual
aliasing (a whole corridor mistaken for another). Either way the run is one piece of evidence, not many:
the group is the unit that the group-wise verification of :mod:`rsm_graph.study.verify` accepts or rejects.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .. import chi2, se2


def odometry_step_covariance(graph) -> np.ndarray:
    """Mean covariance of one odometry step (zero if the graph has no odometry)."""
    odo = graph.odometry_mask()
    if not odo.any():
        return np.zeros((3, 3))
    return np.linalg.inv(np.array([e.information for e, o in zip(graph.edges, odo) if o])).mean(axis=0)


def pair_cycles(graph, lc_index, radius: int, dead_reckoning) -> tuple[np.ndarray, np.ndarray]:
    """(pairs (P, 2) of positions into ``lc_index``, χ² of each pair's small cycle).

    Pairs are loop closures within ``radius`` poses of each other at both ends; the cycle
    z_a⁻¹ ∘ O(lo_a→lo_b) ∘ z_b ∘ O(hi_b→hi_a) runs through the two short odometry segments O, taken from
    ``dead_reckoning`` = (ids, poses), and its covariance is propagated to first order (n steps of the mean
    odometry covariance per segment).
    """
    ij, z, info = graph.arrays()
    ij, z, info = ij[lc_index], z[lc_index], info[lc_index]
    if len(lc_index) < 2:
        return np.zeros((0, 2), dtype=int), np.zeros(0)
    flip = ij[:, 0] > ij[:, 1]
    lo_hi = np.sort(ij, axis=1)
    cov = np.linalg.inv(info)
    cov[flip] = se2.transport(z[flip], cov[flip])
    z = np.where(flip[:, None], se2.inverse(z), z)
    pairs = cKDTree(lo_hi.astype(float)).query_pairs(radius, p=np.inf, output_type="ndarray")
    if not len(pairs):
        return np.zeros((0, 2), dtype=int), np.zeros(0)
    ids, P = dead_reckoning
    pos = np.searchsorted(np.asarray(ids), lo_hi)
    a, b = pairs[:, 0], pairs[:, 1]
    o1 = se2.between(P[pos[a, 0]], P[pos[b, 0]])
    o2 = se2.between(P[pos[b, 1]], P[pos[a, 1]])
    step_cov = odometry_step_covariance(graph)
    n1 = np.abs(lo_hi[a, 0] - lo_hi[b, 0])[:, None, None]
    n2 = np.abs(lo_hi[a, 1] - lo_hi[b, 1])[:, None, None]
    tail_b = se2.compose(z[b], o2)
    loop = se2.compose(se2.inverse(z[a]), se2.compose(o1, tail_b))
    sigma = (se2.transport(se2.inverse(loop), cov[a]) + se2.transport(se2.inverse(tail_b), n1 * step_cov)
             + se2.transport(se2.inverse(o2), cov[b]) + n2 * step_cov)
    e = se2.log(loop)
    return pairs, np.einsum("ni,nij,nj->n", e, np.linalg.inv(sigma), e)


def supported(graph, lc_index, radius: int, dead_reckoning, gate: float = chi2.quantile(0.999)) -> np.ndarray:
    """Loop closures confirmed by a *consistent* neighbour: another loop closure within ``radius`` poses at
    both ends (real ones come in runs along a revisited stretch, forwards (i+m, j+m) or backwards
    (i+m, j−m)) whose small cycle with it (:func:`pair_cycles`) is the identity within ``gate`` (χ²).

    The test involves only short odometry segments, so it works however far the dead reckoning has
    drifted. A random wrong edge almost never has such a partner; mutually consistent groups do and are
    left to the robust stage (the support screen of the screened method, :mod:`rsm_graph.study.solve`).
    ``dead_reckoning`` = (ids, poses) composed along the odometry.
    """
    pairs, r2 = pair_cycles(graph, lc_index, radius, dead_reckoning)
    out = np.zeros(len(lc_index), dtype=bool)
    ok = pairs[r2 <= gate]
    out[ok[:, 0]] = True
    out[ok[:, 1]] = True
    return out


def components(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected-component label (0 … G−1, in order of first member) of each of n items."""
    parent = np.arange(n)

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in pairs:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(k) for k in range(n)])
    _, labels = np.unique(roots, return_inverse=True)
    return labels.astype(int)


def loop_closure_groups(graph, lc_index, radius: int, dead_reckoning, gate: float) -> np.ndarray:
    """Group label of each loop closure: components of the pairs whose small cycle passes ``gate``."""
    pairs, r2 = pair_cycles(graph, lc_index, radius, dead_reckoning)
    return components(len(lc_index), pairs[r2 <= gate])
