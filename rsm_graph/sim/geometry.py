"""2D geometry for simulated worlds and a vectorised ray caster.

A world's static and moving shapes reduce to two arrays: ``segments`` (S, 4) rows ``x0 y0 x1 y1`` and
``circles`` (C, 3) rows ``cx cy r``. :func:`raycast` returns, per beam, the distance to the first hit and
the index of the shape hit, so that callers can tell which returns came from moving bodies.
"""
from __future__ import annotations

import numpy as np

NO_HIT = -1


def box_segments(cx: float, cy: float, w: float, h: float, yaw: float = 0.0) -> np.ndarray:
    """The four sides of a w×h rectangle centred at (cx, cy), rotated by yaw: (4, 4) segments."""
    hx, hy = w / 2.0, h / 2.0
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = np.cos(yaw), np.sin(yaw)
    corners = corners @ np.array([[c, s], [-s, c]]) + [cx, cy]
    return np.hstack([corners, np.roll(corners, -1, axis=0)])


def polyline_segments(points, closed: bool = False) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    return np.hstack([pts[:-1], pts[1:]])


def raycast(origin, angles, segments=None, circles=None, max_range: float = 30.0):
    """Cast rays from ``origin`` (x, y) in world directions ``angles`` (B,).

    Returns ``(ranges, hit)``: ranges (B,) with ``inf`` where nothing is hit within ``max_range``, and the
    index of the shape hit (segments first, then circles offset by len(segments)), ``NO_HIT`` otherwise.
    """
    ox, oy = float(origin[0]), float(origin[1])
    angles = np.asarray(angles, dtype=float)
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    n_beams = angles.shape[0]
    best = np.full(n_beams, np.inf)
    hit = np.full(n_beams, NO_HIT, dtype=int)
    n_seg = 0
    if segments is not None and len(segments):
        seg = np.asarray(segments, dtype=float)
        n_seg = len(seg)
        ax, ay = seg[:, 0][None, :] - ox, seg[:, 1][None, :] - oy
        ex, ey = (seg[:, 2] - seg[:, 0])[None, :], (seg[:, 3] - seg[:, 1])[None, :]
        denom = dx * ey - dy * ex  # cross(d, e)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax * ey - ay * ex) / denom   # distance along the ray
            u = (ax * dy - ay * dx) / denom   # position along the segment
        ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
        t = np.where(ok, t, np.inf)
        idx = np.argmin(t, axis=1)
        tmin = t[np.arange(n_beams), idx]
        better = tmin < best
        best[better] = tmin[better]
        hit[better] = idx[better]
    if circles is not None and len(circles):
        cir = np.asarray(circles, dtype=float)
        fx, fy = ox - cir[:, 0][None, :], oy - cir[:, 1][None, :]
        b = fx * dx + fy * dy
        c = fx * fx + fy * fy - (cir[:, 2] ** 2)[None, :]
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        t1, t2 = -b - sq, -b + sq
        t = np.where(t1 > 1e-9, t1, np.where(t2 > 1e-9, t2, np.inf))
        t = np.where(np.isnan(t), np.inf, t)
        idx = np.argmin(t, axis=1)
        tmin = t[np.arange(n_beams), idx]
        better = tmin < best
        best[better] = tmin[better]
        hit[better] = idx[better] + n_seg
    far = best > max_range
    best[far] = np.inf
    hit[far] = NO_HIT
    return best, hit
