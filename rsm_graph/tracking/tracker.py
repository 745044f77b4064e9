"""The tracker: every scan matched against the local map of the newest keyframes; keyframes and the
sequential edges of the pose graph.

All poses are of the *laser* frame (world_T_laser). Every scan is matched against the local map (submap)
of the last few keyframes, in the frame of the newest keyframe; a scan far enough from that keyframe
(distance / angle / time) becomes a keyframe and its match a graph edge, beside the wheel-odometry edge.
A non-keyframe scan keeps its match to the keyframe (:mod:`.trajectory`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se2
from ..backend import edge_policy, odometry
from ..graph import PoseGraph
from ..stopwatch import Stopwatch, now
from .decision import Candidate, choose, corroborated, gate, innovation_chi2
from .dynamics import OnlinePrior
from .keyframes import is_keyframe
from .motion import MotionPrior, fuse
from .preprocess import scan_points, voxel_downsample
from .submap import merge
from .trajectory import ScanRecords


@dataclass
class Keyframe:
    scan_index: int
    stamp: float
    odom: np.ndarray | None  # world_T_laser by odometry
    points: np.ndarray  # preprocessed laser-frame points
    scan: object  # the Scan (for the occupancy map)


@dataclass
class TrackingStats:
    actions: dict = field(default_factory=lambda: {a: 0 for a in edge_policy.ACTIONS})
    nonkeyframe_actions: dict = field(default_factory=lambda: {a: 0 for a in edge_policy.ACTIONS})
    inlier_ratios: list = field(default_factory=list)
    condition_numbers: list = field(default_factory=list)
    skipped_scans: int = 0  # too few points to match
    prior_choices: dict = field(default_factory=dict)  # tracking.decision.Choice.reason → count
    #: per keyframe after the first: (edge-policy action of its match, "drop" if none; inlier ratio;
    #: condition number), NaN where no match was tried
    keyframe_matches: list = field(default_factory=list)
    clock: Stopwatch = field(default_factory=Stopwatch)  # stages read (preprocessing) and matching


class Tracker:
    """Scans in (:meth:`add_scan`); keyframes, their front-end poses and the sequential edges out.

    ``poses`` are the keyframes' current estimates (front end, moved by :meth:`set_poses` after a
    loop-closure optimisation), ``travelled`` the path length at each keyframe, ``graph`` the pose graph
    the loop closer adds to, ``scans`` where every scan hangs on the keyframe chain.
    """

    def __init__(self, config):
        self.cfg = config
        self.keyframes: list[Keyframe] = []
        self.poses: list[np.ndarray] = []
        self.travelled: list[float] = []
        self.graph = PoseGraph()
        self.stats = TrackingStats()
        self.scans = ScanRecords()
        self.motion = MotionPrior()
        self.persistence = OnlinePrior(config.matcher, config.dynamics.prior_weights)
        self.target = None  # prepared local map of the newest keyframe
        self.map_keyframes = config.submap.keyframes if config.loop_closure.enabled \
            else config.submap.keyframes_without_loops

    def add_scan(self, scan) -> int | None:
        """Track one scan; returns the index of the keyframe it became, else None."""
        t0 = now()
        odom = scan.laser_odom()
        pts = self._points(scan, odom)
        n = len(self.scans)
        self.stats.clock.add("read", t0)
        usable = len(pts) >= self.cfg.preprocess.min_points
        if not usable:
            self.stats.skipped_scans += 1
        if not self.keyframes:
            self.scans.add(scan.stamp, odom, -1, None)
            if usable:
                self._new_keyframe(n, scan, pts, odom, None, None)
                self.motion.remember(scan.stamp, 0, np.zeros(3), odom)
                self.motion.restart_span(0, np.zeros(3), odom)
                return 0
            return None
        t0 = now()
        last = self.keyframes[-1]
        rel_odom = None if odom is None or last.odom is None else se2.between(last.odom, odom)
        guesses = self.motion.guesses(scan.stamp, odom, rel_odom, self.poses)
        want_kf = is_keyframe(guesses[0], scan.stamp - last.stamp, self.cfg.keyframes)
        match, decision, rel = None, None, None
        if usable and (want_kf or self.cfg.nonkeyframes == "match" or rel_odom is None):
            weights = self.persistence.weights(pts, se2.compose(self.poses[-1], guesses[0]))
            prior, prior_cov, plausible = self.motion.odometry_prior(scan.stamp, odom, rel_odom, guesses,
                                                                     self.poses, self.cfg)
            span = self.motion.span_prediction(odom, self.poses, self.cfg) if plausible is not False else None
            reasons = []
            refused = self.motion.unheeded_prediction(odom, self.poses) if span is not None else None
            match, decision = best_match(guesses, lambda guess, **kw: self._match(pts, guess, weights, **kw),
                                         self.cfg, prior, prior_cov, self.stats.prior_choices, plausible, span,
                                         reasons, refused, self._last_motion(scan.stamp))
            self.motion.heed(len(self.keyframes) - 1, self._refused(match, prior, prior_cov, reasons[-1]), odom)
            if decision.action != "drop":
                # the front end's own estimate of kf_T_scan: the match, with odometry filling in what it
                # cannot observe (a degenerate corridor match says nothing about motion along the corridor)
                rel = match.pose
                if rel_odom is not None:
                    rel = fuse(rel, decision.covariance, rel_odom, odometry.covariance(rel_odom, self.cfg.odometry))
                self.motion.last_rel = rel
                want_kf = is_keyframe(rel, scan.stamp - last.stamp, self.cfg.keyframes)
        self.motion.prev_odom = odom
        if match is None:
            self.motion.heed(0, None, None)  # not matched: nothing was refused
        if usable:
            self.persistence.remember(pts, se2.compose(self.poses[-1], rel if rel is not None else guesses[0]))
        placed = rel if rel is not None or decision is None or reasons[-1] != "prior" else prior
        self.motion.remember(scan.stamp, len(self.keyframes) - 1, placed, odom)
        self.stats.clock.add("matching", t0)
        if want_kf and usable:
            self.scans.add(scan.stamp, odom, len(self.keyframes), np.zeros(3))
            self._new_keyframe(n, scan, pts, odom, match, decision, rel_odom, rel)
            self.motion.restart_span(len(self.keyframes) - 1, np.zeros(3), odom)
            self.stats.actions[decision.action if decision else "drop"] += 1
            nan = float("nan")
            self.stats.keyframe_matches.append((decision.action if decision else "drop",
                                                float(match.inlier_ratio) if match else nan,
                                                float(match.condition_number) if match else nan))
            return len(self.keyframes) - 1
        if match is not None and reasons[-1] in ("overruled", "no prior"):
            self.motion.restart_span(len(self.keyframes) - 1, rel, odom)  # placed against its odometry step
        self.scans.add(scan.stamp, odom, len(self.keyframes) - 1, rel)
        if decision is not None:
            self.stats.nonkeyframe_actions[decision.action] += 1
        return None

    def _last_motion(self, stamp):
        """kf_T_scan if the robot repeated its last motion (at any interval), or None."""
        cv = self.motion.constant_velocity(stamp, self.poses, any_interval=True)
        return None if cv is None else se2.between(self.poses[-1], cv)

    def _refused(self, match, prior, prior_cov, reason):
        """The best match's kf_T_scan where the span gate alone refused it (the motion prior stood, the match
        fitted its own step), else None."""
        if reason != "prior" or not self.cfg.motion_prior.span_gate:
            return None
        d = _decide(match, self.cfg)
        if d.action == "drop" or innovation_chi2(match.pose, d.covariance, prior, prior_cov) > \
                gate(self.cfg.motion_prior.gate_probability):
            return None
        return match.pose

    def _points(self, scan, odom) -> np.ndarray:
        """The scan's preprocessed points, de-skewed when its sweep has a duration."""
        duration = scan.duration
        last_stamp = self.scans.stamps[-1] if len(self.scans) else None
        velocity = self.motion.velocity(float(scan.stamp), odom, last_stamp, self.poses) if duration > 0 else None
        return voxel_downsample(scan_points(scan, self.cfg.preprocess, velocity, duration), self.cfg.preprocess.voxel)

    def _match(self, pts, guess, weights=None, initial_search=None):
        from ..frontend.matcher import match_scans

        res = match_scans(pts, self.target, initial_guess=guess, config=self.cfg.matcher, prior_weights=weights,
                          initial_search=initial_search)
        self.stats.inlier_ratios.append(float(res.inlier_ratio))
        self.stats.condition_numbers.append(float(res.condition_number))
        return res

    def _new_keyframe(self, n, scan, pts, odom, match, decision, rel_odom=None, rel=None) -> None:
        k = len(self.keyframes)
        if k == 0:
            pose = odom if odom is not None else np.zeros(3)
            self.travelled.append(0.0)
        else:
            if rel is None:
                rel = rel_odom if rel_odom is not None else self.motion.last_rel
            pose = se2.compose(self.poses[-1], rel)
            self.travelled.append(self.travelled[-1] + float(np.hypot(rel[0], rel[1])))
        self.keyframes.append(Keyframe(n, float(scan.stamp), odom, pts, scan))
        self.poses.append(pose)
        self.graph.add_node(k, pose)
        if k > 0:
            self._add_sequential_edges(k, match, decision, rel_odom)
        self._build_target()

    def _add_sequential_edges(self, k, match, decision, rel_odom) -> None:
        if decision is not None and decision.action != "drop":
            self.graph.add_edge(k - 1, k, match.pose, decision.covariance, "match")
        if rel_odom is not None:
            self.graph.add_edge(k - 1, k, rel_odom, odometry.covariance(rel_odom, self.cfg.odometry), "odometry")
        elif decision is None or decision.action == "drop":
            # no odometry and no usable match: a very weak factor keeps the graph connected
            self.graph.add_edge(k - 1, k, se2.between(self.poses[k - 1], self.poses[k]),
                                odometry.missing_covariance(self.cfg.odometry), "odometry")

    def local_map(self, indices, frame: int) -> np.ndarray:
        """The points of keyframes ``indices`` merged in keyframe ``frame``'s frame (current estimates)."""
        return merge([self.keyframes[i].points for i in indices], np.array([self.poses[i] for i in indices]),
                     self.poses[frame], self.cfg.submap.voxel)

    def _build_target(self) -> None:
        from ..frontend.correspondences import prepare_target

        k = len(self.keyframes) - 1
        pts = self.local_map(range(max(0, k - self.map_keyframes + 1), k + 1), k)
        self.target = prepare_target(pts, self.cfg.matcher) if len(pts) >= 3 else None

    def set_poses(self, poses) -> None:
        """Move the keyframes to new estimates (rows in keyframe order), e.g. after a loop-closure
        optimisation, and rebuild the local map the next scan is matched against."""
        self.poses = [p for p in poses]
        self._build_target()

    def scan_poses(self, kf_poses: np.ndarray) -> np.ndarray:
        """A pose for every scan given optimised keyframe poses (see :mod:`.trajectory`)."""
        return self.scans.poses(self.keyframes, kf_poses)


def best_match(guesses, match, config, prior=None, prior_cov=None, choices: dict | None = None,
               plausible: bool = True, span=None, reasons: list | None = None, refused=None, fallback=None):
    """(MatchResult, EdgeDecision) of the match taken among those started from ``guesses`` (best first):
    ``match(guess, initial_search=None)`` matches the scan from one guess, ``config`` is the PipelineConfig
    (matcher, edge policy, motion prior), ``prior`` / ``prior_cov`` the odometry's prediction of kf_T_scan
    and its covariance (None: no prior), ``choices`` counts the decisions by reason; a prior that is not
    ``plausible`` (it contradicts the constant-velocity prediction) counts only where the candidates
    corroborate it (:func:`~rsm_graph.tracking.decision.corroborated`); ``span`` the odometry's
    (prediction, covariance) over the span it has been followed (:meth:`.MotionPrior.span_prediction`);
    ``reasons`` gets the decision's reason appended; ``refused`` where the last scan's best match, refused by
    the span gate alone, puts this scan (:meth:`.MotionPrior.unheeded_prediction`); ``fallback`` a guess of
    kf_T_scan that does not come from the odometry (the robot's last step repeated, at any interval), matched
    with the search only when the edge policy dropped every match from ``guesses``. A prior that is
    ``plausible`` (True: checked against
    the constant-velocity prediction and agreeing) is seconded by that second motion model and cannot be
    overruled.

    The scan is matched from the first guess, and from each other guess that could lead elsewhere. A later
    guess is skipped when the best match so far is good (kept, inlier ratio at least
    ``auto_min_inlier_ratio``) and lies within ``auto_max_correction`` of it: matching from there would end
    in the same place. A guess farther off is a second hypothesis and is matched too. Of the candidates,
    :func:`~rsm_graph.tracking.decision.choose` takes the one the scans' evidence and the motion prior
    support together; when every candidate contradicts the prior, the matcher also refines locally from the
    prior itself (a second optimum there makes the scans ambiguous). When the prior stands against every
    candidate, the best match is returned with a "drop" decision: no match edge, the odometry increment
    stands.
    """
    best, tried = None, []
    max_xy, max_theta = config.matcher.auto_max_correction
    for n, guess in enumerate(guesses):
        if n and any(np.allclose(guess, g, atol=1e-3) for g in guesses[:n]):
            continue
        if n and best is not None and best[1].action != "drop" and \
                best[0].inlier_ratio >= config.matcher.auto_min_inlier_ratio:
            d = se2.between(best[0].pose, guess)
            if np.hypot(d[0], d[1]) <= max_xy and abs(d[2]) <= max_theta:
                continue
        m = match(guess)
        decision = _decide(m, config)
        tried.append((m, decision))
        if best is None or (decision.action != "drop" and
                            (best[1].action == "drop" or m.inlier_ratio > best[0].inlier_ratio)):
            best = (m, decision)
    best = _fallback(fallback, guesses, match, config, best, tried)
    if prior is not None and plausible is False and not corroborated(_candidates(tried), prior, prior_cov,
                                                                config.motion_prior):
        prior = prior_cov = None
    choice = _choose(tried, prior, prior_cov, config, span, plausible is True, refused)
    if prior is not None and choice.reason in ("overruled", "prior"):
        m = match(prior, initial_search="never")
        tried.append((m, _decide(m, config)))
        choice = _choose(tried, prior, prior_cov, config, span, plausible is True, refused)
    if choices is not None:
        choices[choice.reason] = choices.get(choice.reason, 0) + 1
    if reasons is not None:
        reasons.append(choice.reason)
    if choice.index is None:
        if choice.reason == "prior":  # every match contradicts the odometry, none clearly: no match edge
            return best[0], edge_policy.EdgeDecision("drop", None, "contradicts the motion prior")
        return best
    return tried[choice.index]


def _fallback(fallback, guesses, match, config, best, tried):
    """``best`` after matching ``fallback`` with the search where every match from ``guesses`` failed (the
    edge policy dropped them all): where the odometry jumped by more than the search window, matching from
    it cannot find the scan, so the robot's last motion is a second, independent hypothesis (the choice
    still holds it to the motion prior). The match is appended to ``tried``."""
    if fallback is None or best is None or best[1].action != "drop" or \
            any(np.allclose(fallback, g, atol=1e-3) for g in guesses):
        return best
    m = match(fallback, initial_search="always")
    decision = _decide(m, config)
    tried.append((m, decision))
    return (m, decision) if decision.action != "drop" else best


def _decide(m, config):
    return edge_policy.decide(m.pose, m.covariance, m.inlier_ratio, m.degenerate, m.weak_direction, m.converged,
                              config.edge_policy)


def _candidates(tried):
    return [Candidate(m.pose, d.covariance if d.action != "drop" else None, float(m.inlier_ratio)) for m, d in tried]


def _choose(tried, prior, prior_cov, config, span=None, seconded=False, refused=None):
    return choose(_candidates(tried), prior, prior_cov, config.motion_prior, config.matcher.auto_max_correction,
                  span, seconded, refused)
