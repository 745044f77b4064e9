"""PNG pictures of an occupancy grid with trajectories and loop closures (matplotlib, Agg canvas).

The figure is drawn on its own Agg canvas (no pyplot, no global backend switch), so it works headless
and in threads, and is written atomically.
"""
from __future__ import annotations

import os
from typing import Mapping, Sequence

import numpy as np

from ..atomic import atomic_write
from .occupancy import OccupancyGrid


def plot_trajectory_png(path: str | os.PathLike, grid: OccupancyGrid | None = None,
                        trajectories: Mapping[str, np.ndarray] | None = None,
                        loop_closures: Sequence | None = None, title: str | None = None,
                        dpi: int = 150, size_in: float = 8.0, ellipses: Sequence | None = None) -> None:
    """Draw the grid (grey: unknown, white: free, black: occupied), each trajectory (N, 3) as a line
    with its start marked, each loop closure ((x1, y1), (x2, y2)) as a thin segment and each of
    ``ellipses`` ((x, y), 2x2 position covariance) as its 95 % region, to scale."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=_figsize(grid, trajectories, size_in), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    if grid is not None:
        code, extent = display_codes(grid, 2 * dpi * size_in)
        shade = np.array([0.0, 1.0, 0.8])[code]
        ax.imshow(shade, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=extent,
                  interpolation="nearest")
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]
    for i, (label, poses) in enumerate((trajectories or {}).items()):
        p = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(p) == 0:
            continue
        c = colors[i % len(colors)]
        ax.plot(p[:, 0], p[:, 1], "-", color=c, lw=1.0, label=label)
        ax.plot(p[0, 0], p[0, 1], "o", color=c, ms=4)
    if loop_closures:
        segs = [np.asarray(s, dtype=float).reshape(2, 2) for s in loop_closures]
        ax.add_collection(LineCollection(segs, colors="tab:red", linewidths=0.5, alpha=0.6,
                                         label=f"loop closures ({len(segs)})"))
    if ellipses:
        ax.add_collection(LineCollection([ellipse_outline(c, cov) for c, cov in ellipses], colors="tab:purple",
                                         linewidths=0.6, label=f"95 % position ellipses ({len(ellipses)} keyframes)"))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    if trajectories or loop_closures or ellipses:
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png")


#: χ²(2) 0.95 quantile: the 95 % region of a 2D Gaussian is (p − μ)ᵀ Σ⁻¹ (p − μ) ≤ this
CHI2_2_95 = 5.991464547107979


def ellipse_outline(center, covariance, points: int = 40) -> np.ndarray:
    """(points, 2) outline of the 95 % region of a 2D Gaussian with this mean and covariance."""
    vals, vecs = np.linalg.eigh(0.5 * (np.asarray(covariance, float) + np.asarray(covariance, float).T))
    a = np.linspace(0.0, 2.0 * np.pi, points)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1) * np.sqrt(np.maximum(vals, 0.0) * CHI2_2_95)
    return np.asarray(center, float).reshape(1, 2) + circle @ vecs.T


def display_codes(grid: OccupancyGrid, max_px: float):
    """Cell codes (0 occupied, 1 free, 2 unknown) for drawing, and their extent. A grid with more cells
    than about twice the picture's pixels is reduced in k × k blocks first (a block is occupied if any
    cell is, else free if any cell is): the picture cannot show more, and matplotlib would resample the
    full grid at many times its memory."""
    tri = grid.trinary()
    code = np.where(tri == 1, 0, np.where(tri == 0, 1, 2)).astype(np.int8)
    h, w = code.shape
    k = int(np.ceil(max(h, w) / max_px))
    x0, _x1, y0, _y1 = grid.extent()
    if k > 1:
        ph, pw = -h % k, -w % k
        code = np.pad(code, ((0, ph), (0, pw)), constant_values=2)
        code = code.reshape((h + ph) // k, k, (w + pw) // k, k).min(axis=(1, 3))
        h, w = h + ph, w + pw
    return code, (x0, x0 + w * grid.resolution, y0, y0 + h * grid.resolution)


def _figsize(grid, trajectories, width):
    """Width ``width`` inches, height following the data's aspect ratio (within 0.35–1.5 × width)."""
    if grid is not None:
        x0, x1, y0, y1 = grid.extent()
    else:
        pts = [np.asarray(p, dtype=float).reshape(-1, 3)[:, :2] for p in (trajectories or {}).values()]
        pts = np.vstack(pts) if pts and sum(len(p) for p in pts) else np.zeros((1, 2))
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    return width, width * float(np.clip(aspect, 0.35, 1.5)) + 0.6
