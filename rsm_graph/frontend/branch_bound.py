"""Correlative search by branch and bound over a precomputed max-pyramid of the target's likelihood field.

The score of a pose is the same kind as :mod:`.correlative`'s: the mean over (subsampled) source points of
a likelihood field L = exp(−d²/2σ²) of the target (σ = one cell), read at the cell each moved point falls
in. Here L is quantised to 16 bits once per target (:class:`SearchGrids`), so scores are integer sums:
exact, and comparable without rounding ties.

Poses are searched on the finest grid only: every heading step (chosen so the 90th-percentile source
point moves about one cell) × every cell shift in the window. Branch and bound finds the best of them
without scoring them all: for a block of 2^h × 2^h shifts at one heading, the sum over points of
M_h[i, j] = max L[i : i + 2^h, j : j + 2^h] bounds the score of every shift in the block from above, so
a block whose bound is below a score already reached cannot hold the optimum and is dropped whole. The
pyramid M_0 = L, M_1, … is built once per target and reused by every search against it.

The search runs level by level, vectorised: all roots (top-level blocks at every heading) are scored,
a greedy descent from the best few gives a first reachable score, and every level keeps only the blocks
whose bound reaches it. Blocks are never dropped on ties, so the result is the exhaustive optimum (the
first in heading, x, y order among equal scores). Further candidates (distinct starts for the local
refinement, as in :mod:`.correlative`) are the best poses outside a box around the ones already found,
searched the same way with the bound "at least ``min_ratio`` of the best score".
"""
from __future__ import annotations

import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .correlative import SearchResult

_MAX_POINTS = 160        # source points scored (evenly subsampled), as in the coarse-to-fine search
_LEVELS = 7              # pyramid levels above the field: top blocks of 128 × 128 cells
_QUANT = 65535           # L is stored as round(L · _QUANT) in uint16
_NEAR = 8                # a candidate is distinct if it lies more than this many steps away in x, y or θ
_DESCENTS = 4            # greedy descents from the best roots that set the first bound
_REACH = 5               # cells: the quantised kernel is zero beyond 4.7 cells
_CACHED = 6              # targets whose grids are kept
_CHUNK = 4_000_000       # point lookups per vectorised batch


class SearchGrids:
    """The quantised likelihood field of a target point set and its max-pyramid (built once per target).

    ``likelihood`` is level 0 (uint16, round(L · 65535)) with ``origin`` the world position of cell
    (0, 0)'s centre and ``resolution`` the cell size; ``levels[h]`` is M_h. The field reaches a few cells
    beyond the target's points, where L rounds to zero, so an index clipped into the array reads zero at
    level 0 (a point off the field scores nothing) and, at a level above, the maximum of a block that
    covers the clipped one: still an upper bound.
    """

    def __init__(self, points, resolution: float):
        pts = np.asarray(points, dtype=float)
        self.resolution = float(resolution)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self.origin = lo - _REACH * self.resolution
        shape = np.ceil((hi - lo) / self.resolution).astype(int) + 2 * _REACH + 1
        occ = np.zeros(shape, dtype=bool)
        ij = np.rint((pts - self.origin) / self.resolution).astype(np.int64)
        occ[ij[:, 0], ij[:, 1]] = True
        cx, cy = np.nonzero(occ)
        field = np.zeros(shape, dtype=np.uint16)
        # L = max over occupied cells of the kernel exp(−|Δ|²/2) (exp falls with the distance, so this is
        # exp(−d²/2) at the nearest one): one stamp per kernel offset, each a translation of the occupied
        # cells, so no two writes of one stamp hit the same cell
        for dx in range(-_REACH, _REACH + 1):
            for dy in range(-_REACH, _REACH + 1):
                q = int(np.rint(np.exp(-0.5 * (dx * dx + dy * dy)) * _QUANT))
                if q:
                    gx, gy = cx + dx, cy + dy
                    field[gx, gy] = np.maximum(field[gx, gy], q)
        self.likelihood = field
        self.levels = [field]
        for h in range(_LEVELS):
            m, s = self.levels[-1], 2 ** h
            nxt = m.copy()
            np.maximum(nxt[:-s], m[s:], out=nxt[:-s])
            np.maximum(nxt[:, :-s], nxt[:, s:].copy(), out=nxt[:, :-s])
            self.levels.append(nxt)

    def cells(self, pts, center, thetas):
        """Cell indices (T, P) in x and y of ``pts`` rotated by each of ``thetas`` and moved to ``center``."""
        c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
        qx = c * pts[:, 0] - s * pts[:, 1] + center[0]
        qy = s * pts[:, 0] + c * pts[:, 1] + center[1]
        return (np.rint((qx - self.origin[0]) / self.resolution).astype(np.int64),
                np.rint((qy - self.origin[1]) / self.resolution).astype(np.int64))

    def sums(self, level: int, ix, iy, t, a, b) -> np.ndarray:
        """Σ over points of M_level at cells (ix[t] + a, iy[t] + b) for node arrays t, a, b (int64 sums)."""
        m = self.levels[level]
        out = np.empty(len(t), dtype=np.int64)
        step = max(1, _CHUNK // max(ix.shape[1], 1))
        hx, hy = m.shape[0] - 1, m.shape[1] - 1
        for k in range(0, len(t), step):
            sl = slice(k, k + step)
            gx = np.clip(ix[t[sl]] + a[sl, None], 0, hx)
            gy = np.clip(iy[t[sl]] + b[sl, None], 0, hy)
            out[sl] = m[gx, gy].sum(axis=1, dtype=np.int64)
        return out


_grids: OrderedDict = OrderedDict()  # (id(target), resolution) → (weak reference, SearchGrids)


def grids_for(target, resolution: float) -> SearchGrids:
    """The search grids of a prepared :class:`~.correspondences.Target` (its points are never modified),
    kept for the last few targets: a loop target is searched again by the next keyframes that pass it."""
    key = (id(target), float(resolution))
    hit = _grids.get(key)
    if hit is not None and hit[0]() is target:
        _grids.move_to_end(key)
        return hit[1]
    g = SearchGrids(target.points, resolution)
    _grids[key] = (weakref.ref(target), g)
    while len(_grids) > _CACHED:
        _grids.popitem(last=False)
    return g


def subsample(points, n: int = _MAX_POINTS) -> np.ndarray:
    if len(points) <= n:
        return points
    return points[np.linspace(0, len(points) - 1, n).round().astype(int)]


def headings(pts, center_theta: float, window_theta: float, resolution: float) -> np.ndarray:
    """The heading grid searched: steps that move the 90th-percentile point by about one cell."""
    r_eff = max(float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 90)), 1.0)
    dth = resolution / r_eff
    n = int(np.ceil(window_theta / dth))
    return center_theta + dth * np.arange(-n, n + 1)


@dataclass(frozen=True)
class _Problem:
    grids: SearchGrids
    ix: np.ndarray
    iy: np.ndarray
    n_xy: int
    top: int  # level of the roots


def _children(t, a, b, level, n_xy):
    """The four sub-blocks (level − 1) of blocks (t, a, b) at ``level`` that start inside the window."""
    s = 2 ** (level - 1)
    ct = np.repeat(t, 4)
    ca = np.repeat(a, 4) + np.tile([0, s, 0, s], len(a))
    cb = np.repeat(b, 4) + np.tile([0, 0, s, s], len(b))
    ok = (ca <= n_xy) & (cb <= n_xy)
    return ct[ok], ca[ok], cb[ok]


def _outside(t, a, b, size, avoid):
    """Blocks (t, a..a+size−1, b..b+size−1) not wholly inside the exclusion box of any pose in ``avoid``."""
    keep = np.ones(len(t), dtype=bool)
    for (t0, a0, b0) in avoid:
        inside = ((np.abs(t - t0) <= _NEAR) & (a >= a0 - _NEAR) & (a + size - 1 <= a0 + _NEAR)
                  & (b >= b0 - _NEAR) & (b + size - 1 <= b0 + _NEAR))
        keep &= ~inside
    return keep


def _descend(p: _Problem, t, a, b, level, avoid):
    """Greedy descent from one block to a leaf: (score, (t, a, b)) of the leaf reached, or None."""
    while level > 0:
        t, a, b = _children(np.array([t]), np.array([a]), np.array([b]), level, p.n_xy)
        level -= 1
        keep = _outside(t, a, b, 2 ** level, avoid)
        t, a, b = t[keep], a[keep], b[keep]
        if len(t) == 0:
            return None
        s = p.grids.sums(level, p.ix, p.iy, t, a, b)
        k = int(np.argmax(s))
        t, a, b = int(t[k]), int(a[k]), int(b[k])
    if not _outside(np.array([t]), np.array([a]), np.array([b]), 1, avoid)[0]:
        return None
    return int(p.grids.sums(0, p.ix, p.iy, np.array([t]), np.array([a]), np.array([b]))[0]), (t, a, b)


def _best(p: _Problem, floor: int, avoid=()):
    """The best leaf (score, (t, a, b)) with score ≥ ``floor`` outside the boxes of ``avoid``, or None;
    ties go to the first leaf in (t, a, b) order, as an exhaustive argmax would."""
    step = 2 ** p.top
    rng = np.arange(-p.n_xy, p.n_xy + 1, step)
    t = np.repeat(np.arange(p.ix.shape[0]), len(rng) ** 2)
    a = np.tile(np.repeat(rng, len(rng)), p.ix.shape[0])
    b = np.tile(rng, p.ix.shape[0] * len(rng))
    keep = _outside(t, a, b, step, avoid)
    t, a, b = t[keep], a[keep], b[keep]
    bound = p.grids.sums(p.top, p.ix, p.iy, t, a, b)
    best = floor
    for k in np.argsort(-bound, kind="stable")[:_DESCENTS]:
        if bound[k] < best:
            break
        hit = _descend(p, int(t[k]), int(a[k]), int(b[k]), p.top, avoid)
        if hit is not None:
            best = max(best, hit[0])
    for level in range(p.top, 0, -1):
        keep = bound >= best
        t, a, b = _children(t[keep], a[keep], b[keep], level, p.n_xy)
        keep = _outside(t, a, b, 2 ** (level - 1), avoid)
        t, a, b = t[keep], a[keep], b[keep]
        bound = p.grids.sums(level - 1, p.ix, p.iy, t, a, b)
    ok = bound >= best
    if not ok.any():
        return None
    t, a, b, bound = t[ok], a[ok], b[ok], bound[ok]
    top = bound == bound.max()
    k = np.lexsort((b[top], a[top], t[top]))[0]
    return int(bound[top][k]), (int(t[top][k]), int(a[top][k]), int(b[top][k]))


def branch_bound_search(source, grids: SearchGrids, center, window_xy: float, window_theta: float,
                        candidates: int = 4, min_ratio: float = 0.8) -> SearchResult:
    """Best target_T_source on the finest grid within ``center`` ± (window_xy, window_xy, window_theta).

    ``grids``: the target's :class:`SearchGrids` (their resolution is the search's). Besides the optimum,
    up to ``candidates`` − 1 further distinct poses scoring at least ``min_ratio`` of it are returned (best
    first), as starts for a local refinement. ``coarse_score`` is the optimum's score and ``runner_up``
    the second candidate's (0 if none reaches ``min_ratio``).
    """
    from .. import se2

    c0 = se2.from_pose2(center).astype(float)
    pts = subsample(np.asarray(source, dtype=float))
    res = grids.resolution
    thetas = headings(pts, c0[2], window_theta, res)
    n_xy = int(np.ceil(window_xy / res))
    top = min(_LEVELS, max(0, int(np.ceil(np.log2(2 * n_xy + 1)))))
    ix, iy = grids.cells(pts, c0[:2], thetas)
    p = _Problem(grids, ix, iy, n_xy, top)
    denom = float(len(pts) * _QUANT)
    found = []
    first = _best(p, 0)
    if first is None:
        return SearchResult(pose=c0, score=0.0, coarse_score=0.0, runner_up=0.0, candidates=(c0,),
                            candidate_scores=(0.0,))
    found.append(first)
    floor = int(np.ceil(min_ratio * first[0]))
    while len(found) < candidates:
        hit = _best(p, floor, [f[1] for f in found])
        if hit is None:
            break
        found.append(hit)
    poses = tuple(np.array([c0[0] + res * a, c0[1] + res * b, se2.wrap_angle(thetas[t])]) for _, (t, a, b) in found)
    scores = tuple(s / denom for s, _ in found)
    return SearchResult(pose=poses[0], score=scores[0], coarse_score=scores[0],
                        runner_up=scores[1] if len(scores) > 1 else 0.0, candidates=poses, candidate_scores=scores)
