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
                        dpi: int = 150, size_in: float = 8.0) -> None:
    """Draw the grid (grey: unknown, white: free, black: occupied), each trajectory (N, 3) as a line
    with its start marked, and each loop closure ((x1, y1), (x2, y2)) as a thin segment."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=_figsize(grid, trajectories, size_in), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    if grid is not None:
        tri = grid.trinary()
        shade = np.where(tri == 1, 0.0, np.where(tri == 0, 1.0, 0.8))
        ax.imshow(shade, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=grid.extent(),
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
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    if trajectories or loop_closures:
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png")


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
