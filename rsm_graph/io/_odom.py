"""Odometry at scan stamps, in one streaming pass.

Scans and odometry arrive interleaved (bag order, log order). A scan is held back until an odometry
sample at or after its stamp has arrived, then gets the pose interpolated on SE(2) between the two
samples around it (``se2.interpolate``). Scans before the first sample take the first sample's pose and
scans after the last take the last one (zero-velocity extrapolation; in the logs we read this touches at
most a few scans at the ends). Only a short window of recent samples is kept, so memory stays bounded.
"""
from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

_WINDOW = 512  # odometry samples kept for scans whose stamps lag behind the odometry stream


class OdomInterpolator:
    def __init__(self):
        self._t: deque[float] = deque(maxlen=_WINDOW)
        self._pose: deque[np.ndarray] = deque(maxlen=_WINDOW)
        self._pending: deque = deque()  # (stamp, item) waiting for odometry at or after stamp
        self.n_odom = 0

    @property
    def last_stamp(self) -> float | None:
        return self._t[-1] if self._t else None

    def pose_at(self, t: float) -> np.ndarray:
        ts = self._t
        if t <= ts[0]:
            return self._pose[0]
        if t >= ts[-1]:
            return self._pose[-1]
        k = bisect.bisect_left(ts, t)  # ts[k-1] < t <= ts[k]
        t0, t1 = ts[k - 1], ts[k]
        if t == t1:
            return self._pose[k]
        return interpolate_scalar(self._pose[k - 1], self._pose[k], (t - t0) / (t1 - t0))

    def add_odom(self, t: float, pose) -> list:
        """Add a sample (stamps must not decrease; the caller checks). Returns released (item, pose)."""
        pose = np.asarray(pose, dtype=float)
        if self._t and t == self._t[-1]:
            self._pose[-1] = pose  # same stamp: the later message wins
        else:
            self._t.append(t)
            self._pose.append(pose)
        self.n_odom += 1
        out = []
        while self._pending and self._pending[0][0] <= t:
            st, item = self._pending.popleft()
            out.append((item, self.pose_at(st)))
        return out

    def add_scan(self, t: float, item) -> list:
        if not self._pending and self._t and t <= self._t[-1]:
            return [(item, self.pose_at(t))]
        self._pending.append((t, item))
        return []

    def finish(self) -> list:
        """Release the scans still waiting (after the last odometry sample, or with no odometry: None)."""
        out = [(item, self.pose_at(st) if self._t else None) for st, item in self._pending]
        self._pending.clear()
        return out


def interpolate_scalar(a, b, alpha: float) -> np.ndarray:
    """``se2.interpolate`` for one pair of poses in plain floats: a ∘ Exp(α · Log(a⁻¹ ∘ b)).

    The NumPy version costs ~150 µs a call on 3-vectors, a third of a bag's reading time; this one ~5 µs.
    A test checks the two agree.
    """
    ax, ay, ath = float(a[0]), float(a[1]), float(a[2])
    c, s = math.cos(ath), math.sin(ath)
    dx, dy = float(b[0]) - ax, float(b[1]) - ay
    x, y = c * dx + s * dy, -s * dx + c * dy             # translation of a⁻¹ ∘ b
    w = math.remainder(float(b[2]) - ath, 2 * math.pi)   # its rotation, wrapped
    # Log: V(w)⁻¹ (x, y) with V⁻¹ = [[h cot h, h], [−h, h cot h]], h = w / 2
    h = 0.5 * w
    k = 1.0 - w * w / 12.0 if abs(w) < 1e-9 else h * math.cos(h) / math.sin(h)
    vx, vy = k * x + h * y, -h * x + k * y
    # Exp of α·(vx, vy, w)
    vx, vy, w = alpha * vx, alpha * vy, alpha * w
    if abs(w) < 1e-9:
        so, co = 1.0 - w * w / 6.0, 0.5 * w
    else:
        so, co = math.sin(w) / w, (1.0 - math.cos(w)) / w
    ex, ey = so * vx - co * vy, co * vx + so * vy
    th = math.remainder(ath + w, 2 * math.pi)
    return np.array([ax + c * ex - s * ey, ay + s * ex + c * ey, th])
