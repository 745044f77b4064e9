"""Correlative global alignment (Olson 2009 style), coarse to fine, fully vectorised.

The target is rasterised into a likelihood field L = exp(−d²/2σ²) (d = distance to the nearest target
point, from a Euclidean distance transform, σ = one cell). A pose is scored by the mean of L over the
moved source points. The coarse level scans the whole window (x, y, θ) on a grid 4× the resolution,
with the heading step chosen so the farthest used point moves about one cell; the best few coarse cells
are then rescanned at the full resolution. The local matcher refines the winner.
"""
from __future__ import annotations

import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

_COARSE = 4          # coarse cell = 4 × resolution
_TOP = 4             # coarse candidates rescanned at full resolution
_MAX_POINTS = 160    # source points used for scoring (evenly subsampled)
_MAX_CELLS = 1_500_000
_CACHED_FIELDS = 8   # likelihood fields kept for targets searched again (loop targets are)
_fields: OrderedDict = OrderedDict()


@dataclass(frozen=True)
class SearchResult:
    pose: np.ndarray        # best target_T_source (x, y, θ)
    score: float            # mean likelihood of the moved source points at the fine level, in [0, 1]
    coarse_score: float     # the winner's score at the coarse level
    runner_up: float        # best coarse score of a candidate not adjacent to the winner: a ratio
                            # runner_up / coarse_score near 1 means an ambiguous (aliased) scene
    candidates: tuple = ()  # the distinct fine-level winners, best first (pose is candidates[0])
    candidate_scores: tuple = ()  # their fine-level scores


class _Field:
    def __init__(self, points, lo, hi, res):
        self.res = res
        self.origin = lo - 2 * res
        shape = np.ceil((hi - lo) / res).astype(int) + 5
        occ = np.zeros(shape, dtype=bool)
        ij = np.floor((points - self.origin) / res).astype(int)
        keep = np.all((ij >= 1) & (ij < shape - 1), axis=1)
        occ[ij[keep, 0], ij[keep, 1]] = True
        d = ndimage.distance_transform_edt(~occ) if occ.any() else np.full(shape, np.inf)
        self.L = np.exp(-0.5 * d * d).astype(np.float32)  # σ = one cell
        # a zero border absorbs every clipped index (points off the field score nothing)
        self.L[0, :] = self.L[-1, :] = self.L[:, 0] = self.L[:, -1] = 0.0
        self.shape = shape
        self._win = {}

    def _windows(self, k: int):
        """Sliding (2k+1)² windows over L padded with 2k+2 zero cells: a point's whole block of shifted
        cells is then one contiguous view, and the padding reproduces the clip-to-zero-border exactly."""
        if k not in self._win:
            pad = 2 * k + 2
            self._win[k] = (pad, np.lib.stride_tricks.sliding_window_view(
                np.pad(self.L, pad), (2 * k + 1, 2 * k + 1)))
        return self._win[k]

    def scores(self, pts, centre, thetas, offsets):
        """Mean likelihood for poses (centre_xy + offsets cell shifts, θ in thetas): (T, A, A).

        ``offsets`` is the symmetric integer range -k..k."""
        k = int(offsets[-1])
        pad, win = self._windows(k)
        hi = np.array(win.shape[:2]) - 1
        out = np.empty((len(thetas), len(offsets), len(offsets)), dtype=np.float32)
        chunk = max(1, int(2_000_000 // (len(pts) * len(offsets) ** 2)))
        for a in range(0, len(thetas), chunk):
            th = thetas[a:a + chunk]
            c, s = np.cos(th)[:, None], np.sin(th)[:, None]
            qx = c * pts[:, 0] - s * pts[:, 1] + centre[0]
            qy = s * pts[:, 0] + c * pts[:, 1] + centre[1]
            ix = np.rint((qx - self.origin[0]) / self.res).astype(np.int64)
            iy = np.rint((qy - self.origin[1]) / self.res).astype(np.int64)
            # window start of cell ix - k in the padded grid; starts clipped to either end see only padding
            gx = np.clip(ix + (pad - k), 0, hi[0])
            gy = np.clip(iy + (pad - k), 0, hi[1])
            out[a:a + chunk] = win[gx, gy].mean(axis=1)
        return out


def _field(tgt, lo, hi, res, cache: bool) -> _Field:
    """The likelihood field of ``tgt`` over [lo, hi] at ``res``; with ``cache``, the last few are kept
    (keyed by the array's identity, which a weak reference pins down: the caller promises not to modify
    the array in place, as a prepared Target's points never are)."""
    if not cache:
        return _Field(tgt, lo, hi, res)
    key = (id(tgt), lo.tobytes(), hi.tobytes(), float(res))
    hit = _fields.get(key)
    if hit is not None and hit[0]() is tgt:
        _fields.move_to_end(key)
        return hit[1]
    f = _Field(tgt, lo, hi, res)
    _fields[key] = (weakref.ref(tgt), f)
    while len(_fields) > _CACHED_FIELDS:
        _fields.popitem(last=False)
    return f


def _subsample(points, n):
    if len(points) <= n:
        return points
    return points[np.linspace(0, len(points) - 1, n).round().astype(int)]


def correlative_search(source, target, center, window_xy: float, window_theta: float,
                       resolution: float = 0.05, *, cache: bool = False) -> SearchResult:
    """Best target_T_source within ``center`` ± (window_xy, window_xy, window_theta).

    ``source``/``target`` are (N, 2)/(M, 2) points; ``center`` is (x, y, θ) or a Pose2. Used by the
    matcher when its local solution looks wrong, and by the pipeline to verify loop closures (the
    score and runner-up tell how distinctive the winner is). ``cache=True`` reuses the likelihood fields
    of a ``target`` array searched before (it must not have been modified in place since).
    """
    from .. import se2

    src = np.asarray(source, dtype=float)
    tgt = np.asarray(target, dtype=float)
    c0 = se2.from_pose2(center).astype(float)
    pts = _subsample(src, _MAX_POINTS)
    reach = float(np.max(np.hypot(pts[:, 0], pts[:, 1]))) + window_xy + 1.0
    lo = np.maximum(tgt.min(axis=0), c0[:2] - reach)
    hi = np.minimum(tgt.max(axis=0), c0[:2] + reach)
    if np.any(hi <= lo):
        return SearchResult(pose=c0, score=0.0, coarse_score=0.0, runner_up=0.0, candidates=(c0,))
    r_eff = max(float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 90)), 1.0)

    coarse = _COARSE * resolution
    while np.prod((hi - lo) / coarse) > _MAX_CELLS:  # huge maps: coarsen rather than exhaust memory
        coarse *= 1.5
    fine = coarse / _COARSE
    f_coarse = _field(tgt, lo, hi, coarse, cache)
    dth = coarse / r_eff
    n_th = int(np.ceil(window_theta / dth))
    thetas = c0[2] + dth * np.arange(-n_th, n_th + 1)
    n_xy = int(np.ceil(window_xy / coarse))
    offs = np.arange(-n_xy, n_xy + 1)
    sc = f_coarse.scores(pts, c0[:2], thetas, offs)

    flat = np.argsort(sc, axis=None)[::-1]
    tops = []
    for k in flat[: 50 * _TOP]:
        t, a, b = np.unravel_index(k, sc.shape)
        if all(abs(t - t2) > 1 or abs(a - a2) > 1 or abs(b - b2) > 1 for t2, a2, b2 in tops):
            tops.append((t, a, b))
        if len(tops) == _TOP:
            break
    runner_up = float(sc[tops[1]]) if len(tops) > 1 else 0.0

    f_fine = _field(tgt, lo, hi, fine, cache) if np.prod((hi - lo) / fine) <= 4 * _MAX_CELLS else f_coarse
    step = f_fine.res
    offs_f = np.arange(-_COARSE, _COARSE + 1) if f_fine is not f_coarse else np.array([0])
    fine_hits = []
    for t, a, b in tops:
        centre = c0[:2] + coarse * np.array([offs[a], offs[b]])
        th_f = thetas[t] + (dth / _COARSE) * np.arange(-_COARSE, _COARSE + 1)
        sf = f_fine.scores(pts, centre, th_f, offs_f)
        k = np.unravel_index(int(np.argmax(sf)), sf.shape)
        pose = np.array([centre[0] + step * offs_f[k[1]], centre[1] + step * offs_f[k[2]],
                         se2.wrap_angle(th_f[k[0]])])
        fine_hits.append((float(sf[k]), pose))
    fine_hits.sort(key=lambda h: -h[0])
    return SearchResult(pose=fine_hits[0][1], score=fine_hits[0][0], coarse_score=float(sc[tops[0]]),
                        runner_up=runner_up, candidates=tuple(h[1] for h in fine_hits),
                        candidate_scores=tuple(h[0] for h in fine_hits))
