"""Agreement of a run's map with a reference map after one rigid alignment (logs without ground-truth poses).

The run's map: scan endpoints placed with the run's poses, on a grid of ``cell`` metres, cells hit at least
twice (a passer-by seen once is not a wall). The reference: the occupied cells of a map made separately.
One rigid transform (found by an exhaustive correlation over rotations at 2° and translations on a 0.4 m
grid, then refined by trimmed point-to-point ICP) aligns the run's map to the reference; the score is the
fraction of the run's occupied cells within ``tol`` of a reference occupied cell. A trajectory that tears
leaves parts of its map misplaced under any single alignment, and the score drops. Both handednesses of
the reference are tried (a map file's row order is a convention, not a measurement); the better counts.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import fftconvolve
from scipy.spatial import cKDTree


def run_map_points(scans, laser_poses, cell: float = 0.1, min_hits: int = 2) -> np.ndarray:
    """Centres (K, 2) of the cells hit by at least ``min_hits`` scan endpoints."""
    from rsm_graph import se2

    pts = [se2.transform_points(p, s.points()) for s, p in zip(scans, laser_poses) if s.valid.any()]
    if not pts:
        return np.zeros((0, 2))
    ij = np.floor(np.vstack(pts) / cell).astype(np.int64)
    uniq, counts = np.unique(ij, axis=0, return_counts=True)
    return (uniq[counts >= min_hits] + 0.5) * cell


def grid_points(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Centres of the True cells of a grid whose row r, column c lies at (c, r)·resolution."""
    r, c = np.nonzero(occupied)
    return np.c_[(c + 0.5) * resolution, (r + 0.5) * resolution]


def _rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _coarse(src, ref, cell=0.4, step_deg=2.0):
    lo = ref.min(axis=0) - 2 * cell
    shape = np.ceil((ref.max(axis=0) + 2 * cell - lo) / cell).astype(int) + 1
    near = np.zeros(shape[::-1])
    ij = np.floor((ref - lo) / cell).astype(int)
    near[ij[:, 1], ij[:, 0]] = 1
    near = np.maximum.reduce([np.roll(np.roll(near, dy, 0), dx, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    best = (-1.0, 0.0, np.zeros(2))
    centre = src.mean(axis=0)
    for th in np.radians(np.arange(0.0, 360.0, step_deg)):
        p = (src - centre) @ _rot(th).T
        plo = p.min(axis=0)
        pij = np.floor((p - plo) / cell).astype(int)
        img = np.zeros(pij.max(axis=0)[::-1] + 1)
        np.add.at(img, (pij[:, 1], pij[:, 0]), 1.0)
        corr = fftconvolve(near, img[::-1, ::-1], mode="full")
        k = np.unravel_index(int(np.argmax(corr)), corr.shape)
        if corr[k] > best[0]:
            # corr index (ky, kx) ↔ img cell (0, 0) lands on near cell (ky - H + 1, kx - W + 1)
            off = np.array([k[1] - img.shape[1] + 1, k[0] - img.shape[0] + 1])
            t = lo + off * cell - plo
            best = (float(corr[k]), th, t - _rot(th) @ centre)
    return best[1], best[2]


def _icp(src, tree, ref, theta, t, iters=30, trim=0.5):
    for _ in range(iters):
        p = src @ _rot(theta).T + t
        d, idx = tree.query(p, distance_upper_bound=trim)
        ok = np.isfinite(d)
        if ok.sum() < 10:
            break
        a, b = src[ok], ref[idx[ok]]
        ma, mb = a.mean(axis=0), b.mean(axis=0)
        a0, b0 = a - ma, b - mb
        theta = float(np.arctan2(np.sum(a0[:, 0] * b0[:, 1] - a0[:, 1] * b0[:, 0]), np.sum(a0 * b0)))
        t = mb - _rot(theta) @ ma
        trim = max(0.15, trim * 0.8)
    return theta, t


def agreement(run_points: np.ndarray, reference_points: np.ndarray, tol: float = 0.2) -> dict:
    """Fraction of ``run_points`` within ``tol`` of ``reference_points`` after the best rigid alignment."""
    if len(run_points) < 10 or len(reference_points) < 10:
        return {"fraction": float("nan"), "mirrored": False, "alignment": [0.0, 0.0, 0.0]}
    out = None
    for mirrored in (False, True):
        ref = reference_points * np.array([1.0, -1.0]) if mirrored else reference_points
        tree = cKDTree(ref)
        theta, t = _coarse(run_points, ref)
        theta, t = _icp(run_points, tree, ref, theta, t)
        d, _ = tree.query(run_points @ _rot(theta).T + t)
        frac = float(np.mean(d <= tol))
        if out is None or frac > out["fraction"]:
            out = {"fraction": frac, "mirrored": mirrored, "alignment": [float(t[0]), float(t[1]), float(theta)]}
    return out
