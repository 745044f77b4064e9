"""Where every scan hangs on the keyframe chain, and its pose once the keyframes are optimised.

A keyframe scan is its keyframe; any other scan keeps the keyframe it was matched to and its kept match
(kf_T_scan), so its pose is ``keyframe ∘ match`` after optimisation. Where the match failed (or was not
tried), the pose is the wheel odometry interpolated between the optimised keyframes on either side.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se2


@dataclass
class ScanRecords:
    """One entry per input scan: stamp, keyframe index (-1 before the first keyframe), kf_T_scan from a
    kept match (else None) and the laser's odometry pose (else None)."""

    stamps: list = field(default_factory=list)
    keyframe: list = field(default_factory=list)
    relative: list = field(default_factory=list)
    odom: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.stamps)

    def add(self, stamp: float, odom, keyframe: int, relative) -> None:
        self.stamps.append(float(stamp))
        self.odom.append(odom)
        self.keyframe.append(keyframe)
        self.relative.append(relative)

    def poses(self, keyframes, kf_poses: np.ndarray) -> np.ndarray:
        """A pose for every scan from the optimised keyframe poses (``keyframes`` give stamp and odom)."""
        n = len(self.stamps)
        out = np.empty((n, 3))
        kfs = keyframes
        for s in range(n):
            a, rel, odom = self.keyframe[s], self.relative[s], self.odom[s]
            if a < 0:  # before the first usable scan: odometry back from keyframe 0
                rel = None if odom is None or kfs[0].odom is None else se2.between(kfs[0].odom, odom)
                out[s] = se2.compose(kf_poses[0], rel) if rel is not None else kf_poses[0]
                continue
            if rel is not None:
                out[s] = se2.compose(kf_poses[a], rel)
                continue
            if odom is None or kfs[a].odom is None:
                out[s] = kf_poses[a]
                continue
            b = a + 1
            if b < len(kfs) and kfs[b].odom is not None:
                span = kfs[b].stamp - kfs[a].stamp
                alpha = (self.stamps[s] - kfs[a].stamp) / span if span > 0 else 0.0
                out[s] = odometry_interpolate(kf_poses[a], kf_poses[b], kfs[a].odom, kfs[b].odom, odom, alpha)
            else:
                out[s] = se2.compose(kf_poses[a], se2.between(kfs[a].odom, odom))
        return out


def odometry_interpolate(est_a, est_b, odom_a, odom_b, odom_s, alpha: float) -> np.ndarray:
    """Pose of a scan between keyframes a and b from odometry, bent to fit the optimised keyframes.

    The correction C = (est_a⁻¹ est_b)(odom_a⁻¹ odom_b)⁻¹ (expressed in a's frame) is applied in the
    fraction ``alpha`` ∈ [0, 1] of the interval: est_a ∘ Exp(α Log C) ∘ odom_a⁻¹ odom_s. At α = 0 this is
    est_a, and at the odometry of b with α = 1 exactly est_b.
    """
    c = se2.compose(se2.between(est_a, est_b), se2.inverse(se2.between(odom_a, odom_b)))
    return se2.compose(est_a, se2.compose(se2.exp(alpha * se2.log(c)), se2.between(odom_a, odom_s)))
