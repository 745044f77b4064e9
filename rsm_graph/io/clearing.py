"""Which free-space samples of a beam are clear evidence that a cell is empty (the map's change rule).

A cell a body rested in collects many hits; once the body has left, rays cross the cell, but in
accumulated log-odds a long rest outweighs them. The occupancy grid's change rule instead trusts the
latest consistent evidence: a cell whose last static hit is followed by ``views`` scans that each pass
*clearly* through it is free (:func:`~rsm_graph.io.occupancy.build_grid`, ``clear_views``).

"Clearly" guards the walls. A ray that ends on a surface at incidence φ (angle between the ray and the
surface) runs at perpendicular distance ``s · sin φ`` from that surface at ``s`` before its end point, so
near its end a grazing ray crosses cells that hold the same surface's returns of other beams. A sample
counts as clear only where that distance exceeds the margin ``δ``: a cell holding the sample extends at
most one cell diagonal ``√2 · resolution`` from it, and the surface as drawn by other scans lies within
``k σ`` of this beam's (σ the point-to-surface residual scale between scans: range noise and relative
pose error together), so ``δ = √2 · resolution + k σ`` keeps a clear sample out of every cell the surface
occupies. φ is estimated from the neighbouring returns of the same scan (one and two beams either side);
the smallest estimate counts, so a depth jump (neighbour on another surface, estimate near 0) or a lone
return clears nothing near its end point.
"""
from __future__ import annotations

import math

import numpy as np


def clear_margin(resolution: float, sigma: float, sigmas: float) -> float:
    """δ (m): one cell diagonal plus ``sigmas`` point-to-surface standard deviations."""
    return math.sqrt(2.0) * resolution + sigmas * sigma


def grid_options(config, resolution: float) -> dict:
    """build_grid's change-rule arguments for a PipelineConfig at ``resolution`` (m per cell)."""
    d = config.dynamics
    return dict(clear_views=d.clear_views, clear_earlier=d.clear_earlier,
                clear_margin=clear_margin(resolution, config.matcher.sigma, d.clear_sigmas))


def incidence_sines(ranges: np.ndarray, angles: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per beam, sin φ of its return's surface (the smallest of the estimates from the returns one and two
    beams either side; 0 for a beam with no valid neighbour or no return)."""
    r = np.where(valid, ranges, 0.0)
    p = np.column_stack([r * np.cos(angles), r * np.sin(angles)])
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    n = len(r)
    best = np.full(n, np.inf)
    for d in (1, 2):
        if n <= d:
            continue
        t = p[d:] - p[:-d]                      # from beam j to beam j + d
        ok = valid[d:] & valid[:-d]
        norm = np.hypot(t[:, 0], t[:, 1])
        ok &= norm > 0
        safe = np.where(ok, norm, 1.0)
        for side, uu in ((slice(0, n - d), u[:-d]), (slice(d, n), u[d:])):
            s = np.abs(uu[:, 0] * t[:, 1] - uu[:, 1] * t[:, 0]) / safe
            best[side] = np.where(ok, np.minimum(best[side], s), best[side])
    best[~np.isfinite(best)] = 0.0
    return np.where(valid, best, 0.0)


def clear_distances(ranges, angles, valid, margin: float) -> np.ndarray:
    """Per beam, how far (m) before its end point its samples start to count as clear: ``δ / sin φ``
    (infinite for beams without a return or with no usable neighbour)."""
    s = incidence_sines(np.asarray(ranges, float), np.asarray(angles, float), np.asarray(valid, bool))
    with np.errstate(divide="ignore"):
        return np.where(s > 0, margin / np.maximum(s, 1e-300), np.inf)
