"""Which loop-closure groups the odometry has evidence for: a Bayes factor against "a place anywhere".

A loop closure claims that pose j sits at z from pose i. Two hypotheses explain the measurement:

* H1, a true revisit: z is the odometry's prediction D(i)⁻¹ D(j) up to the chain's accumulated noise and
  the loop closure's own, e ~ N(0, Σ_chain + Σ_z) (linearised at dead reckoning, the odometry's stated
  noise propagated along the chain with the SE(2) adjoint);
* H0, perceptual aliasing: the place recognition matched some other place, so z is uniform over where
  the robot could be, the map's extent × 2π (area of the dead reckoning's bounding box).

The Bayes factor p(e | H1) / p(e | H0) = N(e; 0, S) · V weighs the fit against the prior volume the
odometry leaves open: a loop closure between poses whose relative pose the odometry barely constrains
(a long chain under a conservative noise model) fits almost any z and so proves little. Real wrong
loop closures come in mutually consistent groups (:mod:`rsm_graph.study.groups`) that are one wrong
place, not many, so the unit is the group: one representative per group, one factor V per group.

Groups are admitted greedily by their factor, each conditioned on the groups admitted before it (the
joint Gaussian of all representatives' innovations, updated as in a Kalman filter): true revisits
confirm each other (the first tightens the prediction of the next), independent wrong places do not.
A group is admitted while its log factor is > 0, i.e. H1 more probable than H0 at even prior odds;
nothing here is tuned — the only quantities are the stated noise model and the map's extent.
"""
from __future__ import annotations

import numpy as np

from .. import se2


def chain_covariance(graph, ids, dead) -> np.ndarray | None:
    """(N, 3, 3) covariance G_k of pose k's world-frame left perturbation, pose_k = Exp(ε_k) D(k), under
    the odometry alone (pose 0 fixed); Cov(ε_k, ε_l) = G_min(k, l). None when the odometry is not one
    chain through every pose (then this test does not apply)."""
    ij, z, info = graph.arrays()
    pos = np.searchsorted(ids, ij)
    odo = graph.odometry_mask() & (np.abs(pos[:, 0] - pos[:, 1]) == 1)
    n = len(ids)
    c = np.nonzero(odo)[0]
    lo = pos[c].min(axis=1)
    if len(np.unique(lo)) != n - 1:
        return None
    cov = np.linalg.inv(info[c])
    back = pos[c, 0] > pos[c, 1]
    cov[back] = se2.transport(z[c][back], cov[back])   # the step k → k+1 of a backwards edge
    # parallel odometry edges over one step (e.g. wheel odometry and a scan match) are fused
    fused = np.zeros((n, 3, 3))
    np.add.at(fused, lo + 1, np.linalg.inv(cov))
    Q = np.zeros((n, 3, 3))
    Q[1:] = np.linalg.inv(fused[1:])
    return np.cumsum(se2.transport(dead, Q), axis=0)


def relative_covariance(G, dead, i: int, j: int) -> np.ndarray:
    """Covariance of D(i)⁻¹ D(j) (its right perturbation, Ad(D(j)⁻¹)(ε_j − ε_i)) under the odometry, i < j."""
    A = se2.adjoint(se2.inverse(dead[[j]]))[0]
    return A @ (G[j] - G[i]) @ A.T


def admitted_groups(graph, ids, dead, lc_index, labels, among=None) -> np.ndarray | None:
    """(L,) bool: the loop closures of the groups the odometry has evidence for (module docstring); None
    when the odometry is not one chain. ``labels``: group of each loop closure (positions in
    ``lc_index``); ``among`` (L,) bool: only the groups with a member in it are candidates, represented by
    those members (e.g. the loop closures a χ² stage accepted; default all)."""
    tiers = admitted_tiers(graph, ids, dead, lc_index, labels, among)
    return None if tiers is None else tiers[0]


def admitted_tiers(graph, ids, dead, lc_index, labels, among=None, later: bool = False):
    """(first, second) (L,) bool masks, or None when the odometry is not one chain: ``first`` as
    :func:`admitted_groups`; ``second`` (with ``later``): the groups with no member in ``among``, judged
    by all their members after the first ones and conditioned on those admitted (so the first verdict
    is the same with or without them)."""
    ids = np.asarray(ids)
    G = chain_covariance(graph, ids, dead)
    if G is None or not len(lc_index):
        return None
    L = len(lc_index)
    among = np.ones(L, dtype=bool) if among is None else np.asarray(among, dtype=bool)
    rest = ~np.isin(labels, labels[among]) if later else np.zeros(L, dtype=bool)
    if not among.any() and not rest.any():
        return np.zeros(L, dtype=bool), np.zeros(L, dtype=bool)
    ij, z, info = graph.arrays()
    reps1 = lc_index[_representatives(labels, ij[lc_index], among)]
    reps = np.concatenate([reps1, lc_index[_representatives(labels, ij[lc_index], rest)]])
    model = _Joint(G, dead, np.searchsorted(ids, ij[reps]), z[reps], info[reps])
    span = np.ptp(dead[:, :2], axis=0)
    log_v = float(np.log(np.prod(np.maximum(span, 1.0)) * 2 * np.pi))
    out = []
    for rows in (np.arange(len(reps1)), np.arange(len(reps1), len(reps))):
        chosen = model.greedy(rows, log_v) if len(rows) else np.zeros(0, dtype=int)
        out.append(np.isin(labels, labels[np.searchsorted(lc_index, reps[chosen])]))
    return out[0], out[1]


def _representatives(labels, ij, among) -> np.ndarray:
    """Position of one member per candidate group: the middle one (along the trajectory) of its members
    in ``among``."""
    out = []
    key = ij.min(axis=1)
    if not among.any():
        return np.zeros(0, dtype=int)
    for g in np.unique(labels[among]):
        members = np.nonzero((labels == g) & among)[0]
        out.append(members[np.argsort(key[members])[len(members) // 2]])
    return np.array(out, dtype=int)


class _Joint:
    """The innovations e_r = Log(z⁻¹ D(i)⁻¹ D(j)) of R loop closures, jointly Gaussian under the odometry
    (the right perturbation of D(i)⁻¹ D(j) is Ad(D(j)⁻¹)(ε_j − ε_i), Cov(ε_a, ε_b) = G_min(a, b)) plus
    each loop closure's own noise, conditioned on those admitted so far.

    The conditional covariance P = S − W Wᵀ is kept as its diagonal blocks and the factor W (3 columns
    per admitted one, an incremental Cholesky), with S's columns built when needed: a round costs
    O(R · admitted), and memory O(R · admitted)."""

    def __init__(self, G, dead, pos, z, info):
        self.G, self.i, self.j = G, pos[:, 0], pos[:, 1]
        self.e = se2.log(se2.between(z, se2.between(dead[self.i], dead[self.j])))
        self.A = se2.adjoint(se2.inverse(dead[self.j]))
        self.noise = np.linalg.inv(info)
        R = len(pos)
        self.blocks = np.einsum("rab,rbc,rdc->rad", self.A, self._chain(np.arange(R), self.i, self.j),
                                self.A) + self.noise
        self.mu = np.zeros((R, 3))
        self.W = np.zeros((3 * R, 3 * min(R, 32)))   # factor columns, grown by doubling
        self.k = 0                                   # columns in use

    def _chain(self, rows, i, j):
        """Cov(ε_j − ε_i of each row's loop closure, ε_j − ε_i of the one given by (i, j)) (R, 3, 3)."""
        G, ri, rj = self.G, self.i[rows], self.j[rows]
        return G[np.minimum(rj, j)] - G[np.minimum(rj, i)] - G[np.minimum(ri, j)] + G[np.minimum(ri, i)]

    def column(self, g: int) -> np.ndarray:
        """S[:, g] as (R, 3, 3) blocks."""
        R = len(self.e)
        M = self._chain(np.arange(R), self.i[g], self.j[g])
        col = np.einsum("rab,rbc,dc->rad", self.A, M, self.A[g])
        col[g] += self.noise[g]
        return col

    def scores(self, rows, log_v: float) -> np.ndarray:
        """log Bayes factor log V − ½ log det(2π P_rr) − ½ (e_r − μ_r)ᵀ P_rr⁻¹ (e_r − μ_r) of each row."""
        B = self.blocks[rows]
        d = self.e[rows] - self.mu[rows]
        sign, logdet = np.linalg.slogdet(2 * np.pi * B)
        quad = np.einsum("fi,fij,fj->f", d, np.linalg.inv(B), d)
        return np.where(sign > 0, log_v - 0.5 * logdet - 0.5 * quad, -np.inf)

    def condition(self, g: int) -> None:
        L = np.linalg.cholesky(self.blocks[g])
        R, W = len(self.e), self.W[:, :self.k]
        col = self.column(g).reshape(3 * R, 3) - W @ W[3 * g:3 * g + 3].T          # P[:, g]
        w = np.linalg.solve(L, col.T).T                                             # P[:, g] L⁻ᵀ
        self.mu = self.mu + (w @ np.linalg.solve(L, self.e[g] - self.mu[g])).reshape(R, 3)
        if self.k + 3 > self.W.shape[1]:
            self.W = np.hstack([self.W, np.zeros_like(self.W)])
        self.W[:, self.k:self.k + 3] = w
        self.k += 3
        w = w.reshape(R, 3, 3)
        self.blocks = self.blocks - np.einsum("rij,rkj->rik", w, w)

    def greedy(self, candidates, log_v: float) -> np.ndarray:
        """Admit, one per round, the candidate with the largest log factor given those before, while > 0."""
        free = np.asarray(candidates, dtype=int)
        chosen = []
        while len(free):
            score = self.scores(free, log_v)
            best = int(np.argmax(score))
            if not score[best] > 0:
                break
            chosen.append(free[best])
            self.condition(free[best])
            free = np.delete(free, best)
        return np.array(chosen, dtype=int)
