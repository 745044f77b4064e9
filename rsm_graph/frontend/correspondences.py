"""Target preparation (k-d tree + line normals, built once) and nearest-neighbour correspondences.

The pipeline matches many sources against the same submap: :func:`prepare_target` does the work that
depends on the target only, and ``match_scans`` accepts the resulting :class:`Target` in place of the
(M, 2) array.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True, eq=False)
class Target:
    """A target point set ready for matching.

    ``normals[j]`` is the unit normal of the line fitted to target point j's neighbourhood and
    ``has_normal[j]`` says whether that neighbourhood is line-like (else point-to-point is used there).
    """
    points: np.ndarray
    tree: cKDTree
    normals: np.ndarray
    has_normal: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def check_points(points, name: str, min_points: int = 3) -> np.ndarray:
    """Validate an (N, 2) finite float array; raise ValueError naming the argument otherwise."""
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an (N, 2) array of numbers") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name}: expected shape (N, 2), got {arr.shape}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise ValueError(f"{name}: {bad.sum()} row(s) contain NaN or inf (first: row {rows[0]})")
    if len(arr) < min_points:
        raise ValueError(f"{name}: {len(arr)} point(s), the matcher needs at least {min_points}")
    return arr


def fit_normals(points: np.ndarray, tree: cKDTree, k: int, radius: float, max_curvature: float):
    """Unit normals of lines fitted (PCA) to each point's k nearest neighbours within ``radius``.

    Returns ``(normals (M,2), ok (M,) bool)``; ok is False where fewer than 3 neighbours are in range or
    the neighbourhood is not line-like (curvature λmin/(λmin+λmax) above ``max_curvature``).
    """
    k = min(k, len(points))
    dist, idx = tree.query(points, k=k, distance_upper_bound=radius)
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    valid = dist <= radius
    # a missing neighbour stands in as the point itself: centred on the query point it adds nothing to
    # the sums below, so no (M, k, 2) masking is needed (half the time of a masked mean)
    idx = np.where(valid, idx, np.arange(len(points))[:, None])
    x, y = points[:, 0], points[:, 1]
    dx = x[idx] - x[:, None]
    dy = y[idx] - y[:, None]
    cnt = valid.sum(axis=1)
    sx, sy = dx.sum(axis=1), dy.sum(axis=1)
    inv = 1.0 / np.maximum(cnt, 1)
    # scatter about the neighbourhood mean from sums about the query point (local, so no cancellation)
    cxx = np.einsum("ij,ij->i", dx, dx) - sx * sx * inv
    cyy = np.einsum("ij,ij->i", dy, dy) - sy * sy * inv
    cxy = np.einsum("ij,ij->i", dx, dy) - sx * sy * inv
    # closed-form 2x2 eigen-decomposition: the principal (line) direction has angle phi
    phi = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    normals = np.stack([-np.sin(phi), np.cos(phi)], axis=1)
    half_tr = 0.5 * (cxx + cyy)
    disc = np.sqrt((0.5 * (cxx - cyy)) ** 2 + cxy ** 2)
    lmin, lmax = half_tr - disc, half_tr + disc
    with np.errstate(invalid="ignore", divide="ignore"):
        curvature = np.where(lmax > 0, lmin / (lmin + lmax), 1.0)
    ok = (cnt >= 3) & (curvature <= max_curvature) & (lmax > 0)
    return normals, ok


def prepare_target(points, config=None) -> Target:
    """Build the k-d tree and line normals of a target point set once (reuse it for many sources).

    The normals follow ``config``'s normal_* settings: prepare with the config you will match with.
    """
    from .config import MatchConfig

    cfg = config or MatchConfig()
    pts = check_points(points, "target")
    pts = np.ascontiguousarray(pts)
    tree = cKDTree(pts)
    normals, ok = fit_normals(pts, tree, cfg.normal_neighbors, cfg.normal_radius, cfg.normal_max_curvature)
    return Target(points=pts, tree=tree, normals=normals, has_normal=ok)


def thin_along_scan(points: np.ndarray, spacing: float, min_points: int = 30) -> np.ndarray | None:
    """Indices of the points kept when walking the scan in beam order and keeping one point per
    ``spacing`` metres of path (None = keep all).

    Close-range beams land centimetres apart: they cost as much as far ones but add little, because
    their errors are correlated (same surface patch, same target line). Iterating on the thinned set
    halves the time at no measured loss of accuracy (benchmarks/frontend.py); the final evaluation
    still scores every point.
    """
    if spacing <= 0 or len(points) <= min_points:
        return None
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    cell = np.floor(path / spacing)
    keep = np.flatnonzero(np.concatenate([[True], cell[1:] != cell[:-1]]))
    return keep if len(keep) >= min_points else None


@dataclass(frozen=True)
class Correspondences:
    """Matched pairs after gating and trimming: source index ``src``, target index ``tgt``, distance."""
    src: np.ndarray
    tgt: np.ndarray
    distance: np.ndarray


def find_correspondences(moved_source: np.ndarray, target: Target, gate: float,
                         keep_ratio: float) -> Correspondences:
    """Nearest target point of each (already transformed) source point, gated then trimmed.

    Trimming keeps the ``keep_ratio`` fraction of the gated pairs with the smallest distances (the
    trimmed-ICP rule), so a large unmatched share (movers, new areas) cannot dominate the gate.
    """
    dist, idx = target.tree.query(moved_source, k=1, distance_upper_bound=gate)
    src = np.flatnonzero(np.isfinite(dist))
    d = dist[src]
    if keep_ratio < 1.0 and len(src) > 3:
        n_keep = max(3, int(np.ceil(keep_ratio * len(src))))
        if n_keep < len(src):
            part = np.argpartition(d, n_keep - 1)[:n_keep]
            part.sort()
            src, d = src[part], d[part]
    return Correspondences(src=src, tgt=idx[src], distance=d)
