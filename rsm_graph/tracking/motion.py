"""The motion prior of the tracker: where the next scan probably is, and how fast the laser moves.

The tracker remembers the last two scans as (stamp, keyframe, kf_T_scan) rather than as world poses,
because loop-closure optimisations move the keyframes; world poses are recomputed from the keyframe
estimates when needed. From them and the wheel odometry come the initial guesses of the next match and
the laser's velocity for de-skewing. :func:`fuse` combines a match with odometry for one scan.
"""
from __future__ import annotations

import numpy as np

from .. import chi2, se2


class MotionPrior:
    """The last two scans' relative poses, the previous odometry and the last matched kf_T_scan."""

    def __init__(self):
        self.last_rel = np.zeros(3)  # last matched kf_T_scan (guess when a log has no odometry)
        self.prev_odom = None
        self.recent: list = []  # (stamp, keyframe, kf_T_scan or None if unmatched) of the last two scans
        self.anchor = None  # (keyframe, kf_T_scan, odometry) of the scan where the last odometry reading began
        self.span = None  # (keyframe, kf_T_scan, odometry) of the scan the odometry has been followed from since
        self.span_noise = None  # (last odometry reading of the span, covariance of the span up to it)
        self._span_next = None  # (odometry reading, covariance) of the span to it, asked but not yet remembered
        self.unheeded = None  # (keyframe, kf_T_scan, odometry) of the last scan's best match the span gate refused

    def remember(self, stamp, kf: int, rel, odom=None) -> None:
        """Remember a tracked scan; ``odom`` its odometry reading. A reading repeated exactly is a frozen
        odometry (wheel odometry that stops updating and later catches up in one step): the anchor stays
        at the scan where that reading first appeared, so the catch-up is applied from there."""
        self.recent = (self.recent + [(float(stamp), kf, rel)])[-2:]
        if self._span_next is not None and odom is not None and np.array_equal(self._span_next[0], odom):
            self.span_noise = self._span_next
        self._span_next = None
        if odom is None:
            self.anchor = None
        elif rel is not None and (self.anchor is None or not np.array_equal(odom, self.anchor[2])):
            self.anchor = (kf, rel, np.asarray(odom, float))

    def _base(self, keyframe_poses):
        """(world pose, odometry) the odometry increment to this scan is applied from: the previous scan,
        or, after a frozen reading, the scan where that reading began (None: unknown)."""
        if self.anchor is not None and self.prev_odom is not None and np.array_equal(self.anchor[2], self.prev_odom):
            kf, rel, od = self.anchor
            return se2.compose(keyframe_poses[kf], rel), od
        recent = self.recent_poses(keyframe_poses)
        if recent and recent[-1][1] is not None and self.prev_odom is not None:
            return recent[-1][1], self.prev_odom
        return None

    def frozen(self, odom) -> bool:
        """Whether ``odom`` repeats the previous reading exactly: no measurement of the motion since."""
        return odom is not None and self.prev_odom is not None and np.array_equal(odom, self.prev_odom)

    def constant_velocity(self, stamp, keyframe_poses, any_interval: bool = False):
        """The constant-velocity prediction of this scan's world pose from the last two scans, or None.
        Only across intervals under a second, unless ``any_interval`` (one step per scan without a clock)."""
        recent = self.recent_poses(keyframe_poses)
        if len(recent) < 2 or recent[0][1] is None or recent[1][1] is None:
            return None
        (t0, p0), (t1, p1) = recent
        if not (0 < t1 - t0 < 1.0 and 0 < stamp - t1 < 1.0) and not any_interval:
            return None
        scale = (stamp - t1) / (t1 - t0) if t1 > t0 and stamp > t1 else 1.0
        return se2.compose(p1, se2.exp(min(scale, 3.0) * se2.log(se2.between(p0, p1))))

    def recent_poses(self, keyframe_poses) -> list:
        """(stamp, world pose or None) of the last two scans, recomputed from (keyframe, relative pose):
        loop optimisations move the keyframes."""
        return [(t, None if rel is None else se2.compose(keyframe_poses[k], rel)) for t, k, rel in self.recent]

    def velocity(self, stamp: float, odom, last_stamp: float | None, keyframe_poses) -> np.ndarray | None:
        """The laser's velocity (vx, vy, ω; laser frame, per second) over the interval ending at this scan:
        from wheel odometry when it covers the interval, else the front end's motion between the last two
        scans (constant velocity); None across gaps of a second or more, where neither says much."""
        if odom is not None and self.prev_odom is not None and last_stamp is not None:
            dt = stamp - last_stamp
            return np.array(se2.log_between_one(self.prev_odom, odom)) / dt if 0 < dt < 1.0 else None
        recent = self.recent_poses(keyframe_poses)
        if len(recent) == 2 and recent[0][1] is not None and recent[1][1] is not None:
            dt = recent[1][0] - recent[0][0]
            if 0 < dt < 1.0 and stamp - recent[1][0] < 1.0:
                return np.array(se2.log_between_one(recent[0][1], recent[1][1])) / dt
        return None

    def guesses(self, stamp, odom, rel_odom, keyframe_poses) -> list:
        """Initial guesses of kf_T_scan, best first: the previous scan's pose plus the odometry increment
        since it (odometry errors do not accumulate from the keyframe), then a constant-velocity
        prediction (wheel odometry freezes and then jumps on some robots; a pure odometry guess would
        then start the matcher tens of degrees off), then odometry from the keyframe.

        Beside an odometry guess, the constant-velocity prediction needs scans less than a second apart, as
        the de-skew's velocity does: across longer or clockless intervals it is no guess at all, and matched
        as a second hypothesis it can find a wrong alignment on logs that hold only keyframes. Without
        odometry it is the only motion prior and stays (one step per scan when there is no clock)."""
        kf_pose = keyframe_poses[-1]
        out = []
        recent = self.recent_poses(keyframe_poses)
        if recent and recent[-1][1] is not None:
            base = self._base(keyframe_poses)
            if odom is not None and base is not None:
                out.append(se2.between(kf_pose, se2.compose(base[0], se2.between(base[1], odom))))
            # a frozen reading measures nothing: the constant-velocity guess is matched too, at any interval
            cv = self.constant_velocity(stamp, keyframe_poses, any_interval=not out or self.frozen(odom))
            if cv is not None:
                out.append(se2.between(kf_pose, cv))
        if rel_odom is not None:
            out.append(rel_odom)
        return out or [self.last_rel]

    def restart_span(self, kf: int, rel, odom) -> None:
        """Start the span of followed odometry at this scan: a new keyframe, or a scan placed against its
        odometry step (a glitch the scans overruled, an implausible or missing reading). A frozen reading (see
        :meth:`remember`) dates from the scan where it began: the span starts there, as the step does."""
        if odom is not None and self.anchor is not None and np.array_equal(odom, self.anchor[2]):
            kf, rel = self.anchor[0], self.anchor[1]
        self.span = None if odom is None or rel is None else (kf, np.asarray(rel, float), np.asarray(odom, float))
        self.span_noise = None if self.span is None else (self.span[2], np.zeros((3, 3)))
        self._span_next = None

    def span_prediction(self, odom, keyframe_poses, config):
        """The odometry's prediction of kf_T_scan over the whole span since :meth:`restart_span` and its
        covariance, or (None, None).

        Each step's gate alone lets a match fall short of the odometry by a little at every scan (a group
        walking ahead of the robot down a corridor holds the scans still): step by step within the gate,
        over the span far outside the noise the model gives odometry over that distance. The span's
        covariance is the one the step gates imply: the odometry noise model applied to every increment
        between the readings of the span's remembered scans, composed along the span (independent
        increments, each moved into the frame of the span's end); a single increment from the span's
        start would count the model's per-increment floor once for a span of many steps."""
        from ..backend import odometry

        if self.span is None or odom is None:
            return None, None
        kf, rel, o = self.span
        step = se2.between(o, odom)
        pred = se2.between(keyframe_poses[-1], se2.compose(se2.compose(keyframe_poses[kf], rel), step))
        last, cov = self.span_noise
        inc = se2.between(last, odom)
        cov = se2.transport(se2.inverse(inc), cov) + odometry.covariance(inc, config.odometry)
        self._span_next = (np.asarray(odom, float), cov)
        return pred, cov

    def heed(self, kf: int, refused, odom) -> None:
        """Remember the last scan's best match where the span gate alone refused it (it fitted its own
        step; ``refused`` its kf_T_scan), else forget it (None)."""
        self.unheeded = None if refused is None or odom is None else (kf, np.asarray(refused, float),
                                                                      np.asarray(odom, float))

    def unheeded_prediction(self, odom, keyframe_poses):
        """Where the last scan's refused best match (:meth:`heed`) puts this scan by the odometry step
        since (kf_T_scan), or None. A candidate that fits it departs from the odometry by what was already
        refused at the last scan, not by an error of this step's odometry."""
        if self.unheeded is None or odom is None:
            return None
        kf, rel, o = self.unheeded
        world = se2.compose(se2.compose(keyframe_poses[kf], rel), se2.between(o, odom))
        return se2.between(keyframe_poses[-1], world)

    def odometry_prediction(self, stamp, odom, rel_odom, guesses, keyframe_poses, config):
        """The odometry's prediction of kf_T_scan and its covariance (the motion prior of
        :mod:`.decision`), or (None, None) where there is none or it is implausible (see
        :meth:`odometry_prior`)."""
        prior, cov, plausible = self.odometry_prior(stamp, odom, rel_odom, guesses, keyframe_poses, config)
        return (prior, cov) if plausible is not False else (None, None)

    def odometry_prior(self, stamp, odom, rel_odom, guesses, keyframe_poses, config):
        """(prediction of kf_T_scan, covariance, plausible): the odometry's prediction ((None, None, None)
        where there is no odometry) and whether it agrees with the constant-velocity prediction of the same
        interval (scans less than a second apart, or any interval where the reading is frozen): True, False,
        or None where there is no such prediction to check it against. Odometry
        that froze while the robot moved, or jumped by tens of degrees between two scans, is no prior to
        hold the scans to unless the scans corroborate it (:func:`.decision.corroborated`). After a frozen
        reading the step is taken from the scan where that reading began, so the catch-up step is a prior
        again."""
        from ..backend import odometry
        from .decision import odometry_plausible

        recent = self.recent_poses(keyframe_poses)
        base = self._base(keyframe_poses) if recent and recent[-1][1] is not None else None
        if odom is not None and base is not None:
            step = se2.between(base[1], odom)
            cov = odometry.covariance(step, config.odometry)
            # a frozen reading is held to the constant-velocity prediction at any interval: it is no
            # measurement of motion, and a robot that kept moving contradicts it
            cv = self.constant_velocity(stamp, keyframe_poses, any_interval=self.frozen(odom))
            if cv is not None:
                cv_step = se2.between(base[0], cv)
                if not odometry_plausible(step, cov, cv_step, odometry.covariance(cv_step, config.odometry),
                                          config.motion_prior):
                    return guesses[0], cov, False
                return guesses[0], cov, True
            return guesses[0], cov, None
        if rel_odom is not None:
            return rel_odom, odometry.covariance(rel_odom, config.odometry), None
        return None, None, None


def fuse(match_rel, match_cov, odom_rel, odom_cov, gate: float = chi2.quantile(0.999)) -> np.ndarray:
    """Information-weighted combination of a non-keyframe's match and its odometry (both kf_T_scan).

    The single-node version of what the graph does for keyframes: where the match is weak (a degenerate
    corridor match, inflated along its weak direction) odometry fills in; where it is confident it wins.
    Odometry that disagrees beyond the χ² ``gate`` (3 dof, 99.9 %) is a gross error and is ignored.
    """
    s = match_cov + odom_cov
    if not chi2.mahalanobis2(match_rel, odom_rel, s) <= gate:
        return np.asarray(match_rel, dtype=float)
    d = se2.log(se2.between(match_rel, odom_rel))  # odometry in the match's tangent space
    gain = match_cov @ np.linalg.inv(s)  # Kalman gain of the odometry "measurement"
    return se2.compose(match_rel, se2.exp(gain @ d))
