"""Odometry at scan stamps, in one streaming pass.

Scans and odometry arrive interleaved (bag order, log order). A scan is held back until an odometry
sample at or after its stamp has arrived, then gets the pose interpolated on SE(2) between the two
samples around it (``se2.interpolate``). Scans before the first sample take the first sample's pose and
scans after the last take the last one (zero-velocity extrapolation; in the logs we read this touches at
most a few scans at the ends). Only a short window of recent samples is kept, so memory stays bounded.
"""
from __future__ import annotations

import bisect
from collections import deque

import numpy as np

from ..se2 import interpolate_one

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
        return interpolate_one(self._pose[k - 1], self._pose[k], (t - t0) / (t1 - t0))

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
