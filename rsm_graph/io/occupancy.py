"""Occupancy grids from poses and scans: log-odds ray casting, vectorised per scan.

Each used beam marks the cell of its end point occupied and the cells it passes through free, once per
scan (a cell crossed by ten beams of one scan is one observation, not ten). Free cells are sampled along
each ray every ``resolution / 2``; the cell holding the end point is never also counted free. Beams that
are not ``valid`` (no return) are skipped unless ``no_return_free`` is set, in which case they clear up
to ``max_range``. Log-odds are clamped after every scan (so a cell that changed can change back).

Grid layout: ``log_odds[row, col]`` with row 0 at the *lowest* y and ``origin`` the world (x, y) of the
lower-left corner of cell (0, 0) — the ROS map_server convention, so the YAML origin is ``origin``.

Speed: the work is O(beams × range / resolution) NumPy element operations; ``scan_step`` (use every k-th
scan) and ``beam_step`` (every k-th beam) trade detail for time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..se2 import compose, from_pose2

L_OCC = 0.85    # log-odds added for a hit   (p = 0.70)
L_FREE = -0.4   # log-odds added for a pass  (p = 0.40)
OCC_P, FREE_P = 0.6, 0.45
L_CLAMP = 5.0   # |log-odds| bound (p within 0.0067 … 0.9933): keeps cells able to change their mind


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    log_odds: np.ndarray          # (H, W) float; 0 = unknown/never observed
    observed: np.ndarray          # (H, W) bool: touched by at least one ray
    resolution: float             # m per cell
    origin: tuple[float, float]   # world (x, y) of the lower-left corner of cell (0, 0)

    @property
    def shape(self):
        return self.log_odds.shape

    def probability(self) -> np.ndarray:
        """P(occupied) per cell (0.5 where unobserved)."""
        return 1.0 / (1.0 + np.exp(-self.log_odds))

    def trinary(self, occupied_thresh: float = OCC_P, free_thresh: float = FREE_P) -> np.ndarray:
        """(H, W) int8: 1 occupied (p > occupied_thresh), 0 free (p < free_thresh), -1 unknown/unobserved.

        The defaults make one hit (p 0.70) occupied and one clear pass (p 0.40) free; a cell hit once and
        crossed twice (p 0.51) stays unknown. These are decision thresholds on our probabilities, not the
        map_server YAML thresholds (which only interpret the 0/205/254 pixel values)."""
        p = self.probability()
        out = np.full(self.shape, -1, dtype=np.int8)
        out[self.observed & (p > occupied_thresh)] = 1
        out[self.observed & (p < free_thresh)] = 0
        return out

    def world_to_cell(self, xy) -> np.ndarray:
        """(N, 2) world points → (N, 2) integer (row, col)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.column_stack([row, col])

    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid, for plotting."""
        h, w = self.shape
        x0, y0 = self.origin
        return x0, x0 + w * self.resolution, y0, y0 + h * self.resolution


def _ray_ends(poses, scans, frame, beam_step, max_range, no_return_free, hit_masks=None, margin=None):
    """Per used scan: laser origin (2,), end points (k, 2), hit flags (k,) and, with ``margin`` (the change
    rule's δ), each ray's distance before its end point beyond which its samples are clear (k,)."""
    from .clearing import clear_distances

    out = []
    for n, (pose, scan) in enumerate(zip(poses, scans)):
        laser = compose(pose, from_pose2(scan.laser_offset)) if frame == "base" else np.asarray(pose, float)
        r = scan.ranges[::beam_step]
        a = scan.angles[::beam_step]
        valid = scan.valid[::beam_step]
        hit = valid.copy()
        if hit_masks is not None and hit_masks[n] is not None:
            hit &= np.asarray(hit_masks[n], bool)[::beam_step]
        rr = np.where(valid, r, max_range if (no_return_free and max_range) else 0.0)
        surface = valid.copy()   # the ray ends on a surface (the sample margins are measured from it)
        if max_range is not None:
            hit &= r <= max_range
            surface &= r <= max_range
            rr = np.minimum(rr, max_range)
        use = rr > 0
        ang = a[use] + laser[2]
        ends = np.column_stack([laser[0] + rr[use] * np.cos(ang), laser[1] + rr[use] * np.sin(ang)])
        clear = None
        if margin is not None:
            clear = np.where(surface, clear_distances(scan.ranges, scan.angles, scan.valid, margin)[::beam_step],
                             np.inf)[use]
        out.append((laser[:2], ends, hit[use], clear))
    return out


def _checked_masks(poses, scans, frame, resolution, scan_step, beam_step, hit_masks):
    """build_grid's arguments checked; the hit masks of the scans it uses (every ``scan_step``-th)."""
    if len(poses) != len(scans):
        raise ValueError(f"build_grid: {len(poses)} poses for {len(scans)} scans")
    if frame not in ("base", "laser"):
        raise ValueError(f"build_grid: frame must be 'base' or 'laser', not {frame!r}")
    if not resolution > 0 or scan_step < 1 or beam_step < 1:
        raise ValueError("build_grid: resolution must be > 0 and the steps >= 1")
    if hit_masks is None:
        return None
    hit_masks = list(hit_masks)
    if len(hit_masks) != len(scans):
        raise ValueError(f"build_grid: {len(hit_masks)} hit masks for {len(scans)} scans")
    return hit_masks[::scan_step]


def build_grid(poses, scans: Sequence, resolution: float = 0.05, frame: str = "base", scan_step: int = 1,
               beam_step: int = 1, max_range: float | None = None, no_return_free: bool = False,
               margin: float = 1.0, l_occ: float = L_OCC, l_free: float = L_FREE,
               clamp: float = L_CLAMP, max_cells: int = 64_000_000, hit_masks=None,
               clear_views: int = 0, clear_margin: float | None = None, clear_earlier: bool = False) -> OccupancyGrid:
    """Occupancy grid of ``scans`` seen from ``poses`` ((N, 3) x, y, θ; one per scan).

    ``frame='base'``: poses are robot poses and each scan's ``laser_offset`` is applied; ``'laser'``:
    poses are already laser poses. ``max_range`` clips beams (the part beyond is neither free nor a hit).
    ``hit_masks``: per scan None or a bool array over its beams; a valid beam masked False (a moving
    body's return) still clears the cells its ray crosses but marks no cell occupied.
    ``clear_views`` > 0 turns on the change rule (:mod:`rsm_graph.io.clearing`): a cell whose last
    (unmasked) hit is followed by at least that many scans passing clearly through it, more than
    ``clear_margin`` metres from the surface their ray ends on, keeps only the evidence since: free.
    ``clear_earlier``: so is a cell whose first hit is preceded by that many such scans (a body that
    arrived and stayed: the map then shows what was always there, not the latest state).
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    hit_masks = _checked_masks(poses, scans, frame, resolution, scan_step, beam_step, hit_masks)
    if clear_views < 0 or (clear_views and not (clear_margin is not None and clear_margin >= 0)):
        raise ValueError("build_grid: clear_views must be >= 0, and clear_margin >= 0 when it is > 0")
    rays = _ray_ends(poses[::scan_step], list(scans)[::scan_step], frame, beam_step, max_range, no_return_free,
                     hit_masks, clear_margin if clear_views else None)
    if not rays:
        raise ValueError("build_grid: no scans")
    lo, h, w = _frame(rays, resolution, margin, max_cells)
    L = np.zeros(h * w, dtype=np.float64)
    seen = np.zeros(h * w, dtype=bool)
    last_hit = np.full(h * w, -1, dtype=np.int64)
    # the change rule: scans passing clearly through a cell since its last hit (-1: never hit)
    since = np.full(h * w, -1, dtype=np.int64) if clear_views else None
    before = np.zeros(h * w, dtype=np.int64) if clear_views and clear_earlier else None
    inv = 1.0 / resolution
    for k, (o, ends, hit, clear) in enumerate(rays):
        if len(ends) == 0:
            continue
        occ = _linear(ends[hit], lo, inv, w)
        last_hit[occ] = k
        free, deep = _free_samples(o, ends, lo, inv, w, clear)
        keep = last_hit[free] != k
        free = free[keep]
        # fancy assignment reads all old values before writing, so repeated cells update once
        L[free] = np.maximum(L[free] + l_free, -clamp)
        seen[free] = True
        if since is not None:
            deep = free[deep[keep]]
            if before is not None:
                before[deep] += (since[deep] < 0)
            since[deep] = np.where(since[deep] >= 0, since[deep] + 1, -1)
            since[occ] = 0
        L[occ] = np.minimum(L[occ] + l_occ, clamp)
        seen[occ] = True
    if since is not None:
        evidence = since if before is None else np.where(since >= 0, np.maximum(since, before), -1)
        changed = evidence >= clear_views
        L[changed] = np.minimum(L[changed], np.maximum(evidence[changed] * l_free, -clamp))
    return OccupancyGrid(L.reshape(h, w), seen.reshape(h, w), float(resolution), (float(lo[0]), float(lo[1])))


def _frame(rays, resolution, margin, max_cells):
    """The grid's lower-left corner (on the cell lattice), height and width around every ray."""
    pts = np.vstack([np.vstack([o[None, :], e]) for o, e, _h, _c in rays])
    lo = np.floor((pts.min(axis=0) - margin) / resolution) * resolution
    hi = pts.max(axis=0) + margin
    w = int(math.ceil((hi[0] - lo[0]) / resolution))
    h = int(math.ceil((hi[1] - lo[1]) / resolution))
    if w * h > max_cells:
        raise ValueError(f"build_grid: a {w}x{h} grid at {resolution} m exceeds {max_cells} cells; use a coarser "
                         "resolution or max_range")
    return lo, h, w


def _free_samples(o, ends, lo, inv, w, clear):
    """The cells a scan's rays cross (samples every half cell, strictly before each end point's cell:
    t = 0, ½, 1, … < length − ½; repeated), and which samples lie farther than the ray's ``clear`` distance
    (m) before its end point (all False without ``clear``)."""
    oc = (o - lo) * inv                  # in cell units, relative to the grid corner
    d = (ends - o) * inv
    length = np.hypot(d[:, 0], d[:, 1])
    n = np.maximum(np.ceil(2.0 * length - 1.0).astype(np.int64), 0)
    total = int(n.sum())
    if not total:
        return np.zeros(0, np.int64), np.zeros(0, bool)
    scale = 0.5 / np.maximum(length, 1e-12)
    ray = np.repeat(np.arange(len(n), dtype=np.int32), n)
    t = np.arange(total, dtype=np.float32)
    t -= np.repeat((np.cumsum(n) - n).astype(np.float32), n)
    col = (oc[0] + t * (d[:, 0] * scale).astype(np.float32)[ray]).astype(np.int64)
    row = (oc[1] + t * (d[:, 1] * scale).astype(np.float32)[ray]).astype(np.int64)
    if clear is None:
        deep = np.zeros(total, bool)
    else:
        deep = (length[ray] - 0.5 * t) > (clear * inv)[ray]
    return row * w + col, deep


def _linear(xy, lo, inv, w):
    col = ((xy[:, 0] - lo[0]) * inv).astype(np.int64)
    row = ((xy[:, 1] - lo[1]) * inv).astype(np.int64)
    return row * w + col


#: grid size :func:`plan_grid` keeps to: 16 M cells (4000 × 4000, a 200 m square at 0.05 m), about 300 MB
#: of working memory while ray casting; beyond it the map adapts instead of failing
PLAN_MAX_CELLS = 16_000_000


@dataclass(frozen=True)
class GridPlan:
    """Settings under which :func:`build_grid` fits in ``max_cells``: the requested resolution and no
    range limit when the scans fit, else a range limit for map rays and/or a coarser resolution."""
    resolution: float
    max_range: float | None
    #: why the plan departs from the request (empty when it does not); for warnings and report.json
    note: str = ""


def _cells(lo, hi, resolution, margin):
    size = (hi - lo) + 2 * margin
    return int(math.ceil(size[0] / resolution + 1)) * int(math.ceil(size[1] / resolution + 1))


def plan_grid(poses, scans: Sequence, resolution: float = 0.05, frame: str = "base", scan_step: int = 1,
              beam_step: int = 1, max_range: float | None = None, margin: float = 1.0,
              max_cells: int = PLAN_MAX_CELLS) -> GridPlan:
    """How to build the grid of these scans within ``max_cells`` cells.

    If every ray end fits at ``resolution``, that is the plan. Otherwise map rays are clipped at the
    longest range that fits, but not below the median beam range of the log (stray long beams of a large
    building are clipped; ordinary ones are not); if even that does not fit (the trajectory itself spans
    too much), the resolution is coarsened by the smallest integer factor that fits.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    rays = _ray_ends(poses[::scan_step], list(scans)[::scan_step], frame, beam_step, max_range, False)
    if not rays:
        return GridPlan(resolution, max_range)
    origins = np.vstack([o[None, :] for o, _e, _h, _c in rays])
    ends = [e for _o, e, _h, _c in rays]
    starts = np.vstack([np.repeat(o[None, :], len(e), axis=0) for o, e, _h, _c in rays])
    ends = np.vstack(ends) if ends else np.zeros((0, 2))
    vec = ends - starts
    rng = np.hypot(vec[:, 0], vec[:, 1])

    def extent(limit):
        if limit is None or not len(ends):
            pts = np.vstack([origins, ends])
        else:
            scale = np.minimum(1.0, limit / np.maximum(rng, 1e-12))
            pts = np.vstack([origins, starts + vec * scale[:, None]])
        return pts.min(axis=0), pts.max(axis=0)

    lo, hi = extent(None)
    if _cells(lo, hi, resolution, margin) <= max_cells:
        return GridPlan(resolution, max_range)
    size = f"{hi[0] - lo[0]:.0f} × {hi[1] - lo[1]:.0f} m"
    full = _cells(lo, hi, resolution, margin)
    floor = float(np.median(rng)) if len(rng) else 0.0
    top = float(rng.max()) if len(rng) else 0.0
    def fits(limit, res=resolution):
        return _cells(*extent(limit), res, margin) <= max_cells

    if floor > 0 and fits(floor):
        limit = _longest_fitting(fits, floor, top)
        return GridPlan(resolution, limit if max_range is None else min(limit, max_range),
                        f"the map's rays span {size} ({full} cells at {resolution:g} m, more than {max_cells}): "
                        f"map rays clipped at {limit:g} m (beam ranges: median {floor:.2f} m, max {top:.2f} m)")
    # the trajectory itself spans too much: coarser cells, with the rays clipped at the median beam range
    # only where that saves a resolution step (otherwise every ray is kept)
    k, limit = _coarsening(fits, extent(None), resolution, margin, max_cells), None
    if floor > 0 and _coarsening(fits, extent(floor), resolution, margin, max_cells, floor) < k:
        k, limit = _coarsening(fits, extent(floor), resolution, margin, max_cells, floor), floor
    res = round(resolution * k, 9)
    clip = f", map rays clipped at the median beam range {floor:.2f} m" if limit is not None else ""
    if max_range is not None:
        limit = max_range if limit is None else min(limit, max_range)
    return GridPlan(res, limit, f"the map's rays span {size} ({full} cells at {resolution:g} m, more than "
                                f"{max_cells}): map resolution coarsened to {res:g} m{clip}")


def _longest_fitting(fits, a: float, b: float) -> float:
    """The longest ray range in [a, b] (``fits(a)`` holds) whose grid fits, to a centimetre, rounded down."""
    while b - a > 0.01:
        mid = 0.5 * (a + b)
        a, b = (mid, b) if fits(mid) else (a, mid)
    return math.floor(a * 100) / 100


def _coarsening(fits, bounds, resolution: float, margin: float, max_cells: int, limit=None) -> int:
    """The smallest integer factor k ≥ 2 by which the cells must grow for the grid of ``bounds`` to fit."""
    k = max(2, int(math.sqrt(_cells(*bounds, resolution, margin) / max_cells)))
    while not fits(limit, resolution * k):
        k += 1
    return k
