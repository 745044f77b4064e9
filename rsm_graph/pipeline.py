"""The SLAM pipeline: a scan log in, a pose for every scan (plus graph, map and report) out.

    log → preprocess → scan-to-submap matching (odometry as the guess) → keyframes → edge policy →
    loop closures → GTSAM optimisation → a pose for every scan → outputs

All poses are of the *laser* frame (world_T_laser; the ground-truth relations of the Freiburg benchmark
relate laser poses). Every scan is matched against the submap of the last few keyframes, in the frame of
the newest keyframe; a scan far enough from that keyframe (distance / angle / time) becomes a keyframe
and its match a graph edge. A non-keyframe scan keeps its match to the keyframe, so after optimisation
its pose is ``keyframe ∘ match``; where its match failed, the pose is interpolated with odometry between
the optimised keyframes.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Literal

import numpy as np

from . import se2
from .backend import edge_policy, loop_closure, odometry
from .backend.consistency import chain_poses, conflicting_loops, torn_intervals
from .backend.edge_policy import EdgePolicyConfig
from .backend.graph import PoseGraph
from .backend.loop_closure import LoopClosureConfig
from .backend.odometry import OdometryConfig
from .backend.optimize import BackendConfig, BackendError, optimize
from .config import from_dict, load_yaml, to_dict
from .errors import RsmError
from .frontend.config import MatchConfig
from .keyframes import KeyframeConfig, is_keyframe
from .preprocess import PreprocessConfig, scan_points, voxel_downsample
from .submap import SubmapConfig, merge


@dataclass(frozen=True)
class OutputConfig:
    map_resolution: float = field(default=0.05, metadata=dict(positive=True, help="metres per occupancy-grid cell"))
    map: bool = field(default=True, metadata=dict(help="write map.pgm + map.yaml"))
    png: bool = field(default=True, metadata=dict(help="write trajectory.png (map, trajectory, loop closures)"))


@dataclass(frozen=True)
class SensorConfig:
    """Facts about the log's sensors (the only things a per-log config may state)."""
    scan_topic: str | None = field(default=None, metadata=dict(
        help="bag topic or CARMEN laser message to read (null: found automatically)"))
    odom_topic: str | None = field(default=None, metadata=dict(help="bag odometry topic (null: automatic)"))
    beam_spacing_deg: float | None = field(default=None, metadata=dict(
        positive=True, help="override the stored beam spacing in degrees (null: as stored in the log)"))
    range_max: float | None = field(default=None, metadata=dict(
        positive=True, help="override the stored maximum range in metres (readings at/above it mean no return)"))
    laser_offset: tuple[float, float, float] | None = field(default=None, metadata=dict(
        help="override base_T_laser as [x m, y m, theta deg] (null: from the log, e.g. /tf_static)"))
    scan_duration: float | None = field(default=None, metadata=dict(
        min=0.0, help="seconds from a scan's first to its last beam; scans with a duration > 0 are de-skewed "
                      "with the laser's velocity (wheel odometry, else the front end's last motion); null: as "
                      "the log records it (ROS time_increment; CARMEN logs and many old bags record none); "
                      "0: no de-skewing"))
    check_stamps: bool = field(default=True, metadata=dict(
        help="reject a log whose scan stamps repeat or go backwards; false for logs without a usable clock "
             "(some SLAM-corrected CARMEN logs), which are then taken in file order"))


@dataclass(frozen=True)
class PipelineConfig:
    sensor: SensorConfig = field(default_factory=SensorConfig, metadata=dict(help="sensor facts of the log"))
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig, metadata=dict(help="scan preprocessing"))
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig, metadata=dict(help="keyframe selection"))
    submap: SubmapConfig = field(default_factory=SubmapConfig, metadata=dict(help="local submap for matching"))
    nonkeyframes: Literal["match", "interpolate"] = field(default="match", metadata=dict(
        help="match: every scan is matched to the keyframe submap; interpolate: non-keyframe poses come from "
             "odometry between the optimised keyframes (faster, less accurate)"))
    matcher: MatchConfig = field(default_factory=MatchConfig, metadata=dict(help="scan matcher (front end)"))
    odometry: OdometryConfig = field(default_factory=OdometryConfig, metadata=dict(help="wheel-odometry factors"))
    edge_policy: EdgePolicyConfig = field(default_factory=EdgePolicyConfig, metadata=dict(help="edge policy"))
    loop_closure: LoopClosureConfig = field(default_factory=LoopClosureConfig, metadata=dict(help="loop closures"))
    backend: BackendConfig = field(default_factory=BackendConfig, metadata=dict(help="optimiser and kernel"))
    output: OutputConfig = field(default_factory=OutputConfig, metadata=dict(help="output files"))


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> PipelineConfig:
    """The defaults, updated by the YAML file at ``path`` (validated: unknown keys / bad types are errors)."""
    data = load_yaml(path) if path is not None else {}
    if overrides:
        data = _deep_update(data, overrides)
    try:
        return from_dict(PipelineConfig, data)
    except RsmError as exc:
        if path is None:
            raise
        raise type(exc)(f"{path}: {exc}") from None


def _deep_update(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _deep_update(out.get(k) or {}, v) if isinstance(v, dict) else v
    return out


@dataclass(frozen=True, eq=False)
class RunResult:
    stamps: np.ndarray  # (N,) every input scan
    poses: np.ndarray  # (N, 3) world_T_laser at each stamp
    keyframe_stamps: np.ndarray
    keyframe_poses: np.ndarray
    keyframe_indices: np.ndarray  # index of each keyframe in the scan stream
    graph: PoseGraph
    report: dict
    loop_closures: tuple  # ((keyframe j, keyframe i), ...) accepted and kept
    keyframe_scans: tuple  # the keyframes' Scan objects (for the occupancy map)
    config: PipelineConfig


@dataclass
class _Keyframe:
    scan_index: int
    stamp: float
    odom: np.ndarray | None  # world_T_laser by odometry
    points: np.ndarray
    scan: object


@dataclass
class _Stats:
    actions: dict = field(default_factory=lambda: {a: 0 for a in edge_policy.ACTIONS})
    nonkeyframe_actions: dict = field(default_factory=lambda: {a: 0 for a in edge_policy.ACTIONS})
    inlier_ratios: list = field(default_factory=list)
    condition_numbers: list = field(default_factory=list)
    skipped_scans: int = 0  # too few points to match
    loops_tried: int = 0
    loops_accepted: int = 0
    loops_rejected: dict = field(default_factory=dict)
    loop_optimizations: int = 0
    timings: dict = field(default_factory=lambda: dict(read=0.0, matching=0.0, loop_closure=0.0,
                                                       optimization=0.0, poses=0.0))


class _Tracker:
    """Online part of the pipeline: scan-to-submap matching, keyframes, edges and loop closures."""

    def __init__(self, config: PipelineConfig):
        self.cfg = config
        self.kfs: list[_Keyframe] = []
        self.est: list[np.ndarray] = []  # keyframe world poses (front end, corrected by loop optimisations)
        self.travelled: list[float] = []
        self.graph = PoseGraph()
        self.stats = _Stats()
        self.stamps: list[float] = []
        self.scan_kf: list[int] = []  # keyframe each scan is attached to (-1: before the first keyframe)
        self.scan_rel: list[np.ndarray | None] = []  # kf_T_scan from a kept match, else None
        self.scan_odom: list[np.ndarray | None] = []
        self.target = None  # prepared submap of the newest keyframe
        self.last_rel = np.zeros(3)  # last matched kf_T_scan (guess when a log has no odometry)
        self.prev_odom = None
        self.recent: list = []  # (stamp, keyframe, kf_T_scan or None if unmatched) of the last two scans
        self.last_loop_kf = -(10 ** 9)  # newest keyframe with an accepted loop closure
        self.loops: list[tuple[int, int]] = []
        self._since_opt = 0
        # prepared loop targets by keyframe range: consecutive searches keep finding the same old
        # places, and a target only changes when an optimisation moves the keyframes
        self._loop_targets: dict[tuple[int, int, int], object] = {}
        self._failed: dict[int, float] = {}  # old keyframe → path length when its verification failed
        off = config.sensor.laser_offset
        self.laser_offset = None if off is None else np.array([off[0], off[1], np.radians(off[2])])
        lc = config.loop_closure
        self.submap_keyframes = config.submap.keyframes if lc.enabled else config.submap.keyframes_without_loops
        self.loop_matcher = dataclasses.replace(
            config.matcher, search_window_xy=lc.search_window_xy,
            search_window_theta=float(np.radians(lc.search_window_theta)), search_resolution=lc.search_resolution)

    # -- per scan ---------------------------------------------------------------------------------
    def add_scan(self, scan) -> None:
        t0 = time.perf_counter()
        odom = None
        if scan.odom is not None:
            odom = se2.compose(se2.from_pose2(scan.odom), self.laser_offset
                               if self.laser_offset is not None else se2.from_pose2(scan.laser_offset))
        duration = scan.duration if self.cfg.sensor.scan_duration is None else self.cfg.sensor.scan_duration
        velocity = self._velocity(float(scan.stamp), odom) if duration > 0 else None
        pts = voxel_downsample(scan_points(scan, self.cfg.preprocess, velocity, duration), self.cfg.preprocess.voxel)
        n = len(self.stamps)
        self.stamps.append(float(scan.stamp))
        self.scan_odom.append(odom)
        self.stats.timings["read"] += time.perf_counter() - t0
        usable = len(pts) >= self.cfg.preprocess.min_points
        if not usable:
            self.stats.skipped_scans += 1
        if not self.kfs:
            self.scan_kf.append(-1)
            self.scan_rel.append(None)
            if usable:
                self._new_keyframe(n, scan, pts, odom, None, None)
                self._remember(scan.stamp, 0, np.zeros(3))
            return
        t0 = time.perf_counter()
        last = self.kfs[-1]
        rel_odom = None if odom is None or last.odom is None else se2.between(last.odom, odom)
        guesses = self._guesses(scan.stamp, odom, rel_odom)
        want_kf = is_keyframe(guesses[0], scan.stamp - last.stamp, self.cfg.keyframes)
        match, decision, rel = None, None, None
        if usable and (want_kf or self.cfg.nonkeyframes == "match" or rel_odom is None):
            match, decision = self._match_best(pts, guesses)
            if decision.action != "drop":
                # the front end's own estimate of kf_T_scan: the match, with odometry filling in what it
                # cannot observe (a degenerate corridor match says nothing about motion along the corridor)
                rel = se2.from_pose2(match.pose)
                if rel_odom is not None:
                    rel = fuse(rel, decision.covariance, rel_odom, odometry.covariance(rel_odom, self.cfg.odometry))
                self.last_rel = rel
                want_kf = is_keyframe(rel, scan.stamp - last.stamp, self.cfg.keyframes)
        self.prev_odom = odom
        self._remember(scan.stamp, len(self.kfs) - 1, rel)
        self.stats.timings["matching"] += time.perf_counter() - t0
        if want_kf and usable:
            self.scan_kf.append(len(self.kfs))
            self.scan_rel.append(np.zeros(3))
            self._new_keyframe(n, scan, pts, odom, match, decision, rel_odom, rel)
            self.stats.actions[decision.action if decision else "drop"] += 1
        else:
            self.scan_kf.append(len(self.kfs) - 1)
            self.scan_rel.append(rel)
            if decision is not None:
                self.stats.nonkeyframe_actions[decision.action] += 1

    def _recent_poses(self) -> list:
        """(stamp, world pose or None) of the last two scans, recomputed from (keyframe, relative pose):
        loop optimisations move the keyframes."""
        return [(t, None if rel is None else se2.compose(self.est[k], rel)) for t, k, rel in self.recent]

    def _velocity(self, stamp: float, odom) -> np.ndarray | None:
        """The laser's velocity (vx, vy, ω; laser frame, per second) over the interval ending at this scan:
        from wheel odometry when it covers the interval, else the front end's motion between the last two
        scans (constant velocity); None across gaps of a second or more, where neither says much."""
        if odom is not None and self.prev_odom is not None and self.stamps:
            dt = stamp - self.stamps[-1]
            return np.array(se2.log_between_one(self.prev_odom, odom)) / dt if 0 < dt < 1.0 else None
        recent = self._recent_poses()
        if len(recent) == 2 and recent[0][1] is not None and recent[1][1] is not None:
            dt = recent[1][0] - recent[0][0]
            if 0 < dt < 1.0 and stamp - recent[1][0] < 1.0:
                return np.array(se2.log_between_one(recent[0][1], recent[1][1])) / dt
        return None

    def _guesses(self, stamp, odom, rel_odom) -> list:
        """Initial guesses of kf_T_scan, best first: the previous scan's pose plus the odometry increment
        since it (odometry errors do not accumulate from the keyframe), then a constant-velocity
        prediction (wheel odometry freezes and then jumps on some robots; a pure odometry guess would
        then start the matcher tens of degrees off), then odometry from the keyframe.

        Beside an odometry guess, the constant-velocity prediction needs scans less than a second apart, as
        the de-skew's velocity does: across longer or clockless intervals it is no guess at all, and matched
        as a second hypothesis (``_match_best``) it found wrong alignments on keyframe-only logs (the
        SLAM-corrected csail log, which has no clock: ATE 0.18 → 0.79 m with loop closures off). Without
        odometry it is the only motion prior and stays (one step per scan when there is no clock)."""
        kf_pose = self.est[-1]
        out = []
        recent = self._recent_poses()
        if recent and recent[-1][1] is not None:
            t1, p1 = recent[-1]
            if odom is not None and self.prev_odom is not None:
                out.append(se2.between(kf_pose, se2.compose(p1, se2.between(self.prev_odom, odom))))
            if len(recent) == 2 and recent[0][1] is not None and (
                    not out or (0 < t1 - recent[0][0] < 1.0 and 0 < stamp - t1 < 1.0)):
                t0, p0 = recent[0]
                scale = (stamp - t1) / (t1 - t0) if t1 > t0 else 1.0
                step = se2.exp(min(scale, 3.0) * se2.log(se2.between(p0, p1)))
                out.append(se2.between(kf_pose, se2.compose(p1, step)))
        if rel_odom is not None:
            out.append(rel_odom)
        return out or [self.last_rel]

    def _remember(self, stamp, kf: int, rel) -> None:
        self.recent = (self.recent + [(float(stamp), kf, rel)])[-2:]

    def _match_best(self, pts, guesses):
        """Match from the first guess, and from each other guess that could lead elsewhere; keep the best
        kept match (highest inlier ratio).

        A later guess is skipped when the best match so far is good (kept, inlier ratio at least
        ``auto_min_inlier_ratio``) and lies within ``auto_max_correction`` of it: matching from there would
        end in the same place. A guess farther off is a second hypothesis and is matched too. On mit-csail
        the wheel odometry once jumps by 70° while the constant-velocity prediction is right; against a long
        local map the odometry guess finds a 90° wrong alignment with a passable inlier ratio, and stopping
        there put a 90° error into the chain.
        """
        best = None
        max_xy, max_theta = self.cfg.matcher.auto_max_correction
        for n, guess in enumerate(guesses):
            if n and any(np.allclose(guess, g, atol=1e-3) for g in guesses[:n]):
                continue
            if n and best is not None and best[1].action != "drop" and \
                    best[0].inlier_ratio >= self.cfg.matcher.auto_min_inlier_ratio:
                d = se2.between(se2.from_pose2(best[0].pose), guess)
                if np.hypot(d[0], d[1]) <= max_xy and abs(d[2]) <= max_theta:
                    continue
            match = self._match(pts, self.target, guess)
            decision = self._decide(match)
            if best is None or (decision.action != "drop" and
                                (best[1].action == "drop" or match.inlier_ratio > best[0].inlier_ratio)):
                best = (match, decision)
        return best

    def _match(self, pts, target, guess, config=None, initial_search=None):
        from .frontend.matcher import match_scans

        res = match_scans(pts, target, initial_guess=guess, config=config or self.cfg.matcher,
                          initial_search=initial_search)
        self.stats.inlier_ratios.append(float(res.inlier_ratio))
        self.stats.condition_numbers.append(float(res.condition_number))
        return res

    def _decide(self, match):
        return edge_policy.decide(se2.from_pose2(match.pose), match.covariance, match.inlier_ratio,
                                  match.degenerate, match.weak_direction, match.converged, self.cfg.edge_policy)

    # -- keyframes --------------------------------------------------------------------------------
    def _new_keyframe(self, n, scan, pts, odom, match, decision, rel_odom=None, rel=None) -> None:
        k = len(self.kfs)
        if k == 0:
            pose = odom if odom is not None else np.zeros(3)
            self.travelled.append(0.0)
        else:
            if rel is None:
                rel = rel_odom if rel_odom is not None else self.last_rel
            pose = se2.compose(self.est[-1], rel)
            self.travelled.append(self.travelled[-1] + float(np.hypot(rel[0], rel[1])))
        self.kfs.append(_Keyframe(n, float(scan.stamp), odom, pts, scan))
        self.est.append(pose)
        self.graph.add_node(k, pose)
        if k > 0:
            self._add_sequential_edges(k, match, decision, rel_odom)
        self._build_target()
        if self.cfg.loop_closure.enabled and k % self.cfg.loop_closure.every == 0:
            t0 = time.perf_counter()
            self._close_loops(k)
            self.stats.timings["loop_closure"] += time.perf_counter() - t0

    def _add_sequential_edges(self, k, match, decision, rel_odom) -> None:
        if decision is not None and decision.action != "drop":
            self.graph.add_edge(k - 1, k, se2.from_pose2(match.pose), decision.covariance, "match")
        if rel_odom is not None:
            self.graph.add_edge(k - 1, k, rel_odom, odometry.covariance(rel_odom, self.cfg.odometry), "odometry")
        elif decision is None or decision.action == "drop":
            # no odometry and no usable match: a very weak factor keeps the graph connected
            self.graph.add_edge(k - 1, k, se2.between(self.est[k - 1], self.est[k]),
                                odometry.missing_covariance(self.cfg.odometry), "odometry")

    def _submap(self, indices, frame: int) -> np.ndarray:
        return merge([self.kfs[i].points for i in indices], np.array([self.est[i] for i in indices]),
                     self.est[frame], self.cfg.submap.voxel)

    def _build_target(self) -> None:
        from .frontend.correspondences import prepare_target

        k = len(self.kfs) - 1
        pts = self._submap(range(max(0, k - self.submap_keyframes + 1), k + 1), k)
        self.target = prepare_target(pts, self.cfg.matcher) if len(pts) >= 3 else None

    # -- loop closures ----------------------------------------------------------------------------
    def _close_loops(self, i: int) -> None:
        lc = self.cfg.loop_closure
        poses = np.array(self.est)
        travelled = np.array(self.travelled)
        anchor = travelled[self.last_loop_kf] if self.last_loop_kf >= 0 else 0.0
        radius, window = loop_closure.search_extent(travelled[i] - anchor, lc)
        here = travelled[i]
        self._failed = {j: at for j, at in self._failed.items() if here - at < lc.retry_after}
        cands = loop_closure.candidates(i, poses, travelled, lc, spacing=max(1, lc.submap_keyframes),
                                        radius=radius, set_aside=self._failed)
        if not cands:
            return
        source = self._submap(range(max(0, i - self.submap_keyframes + 1), i + 1), i)
        if len(source) < self.cfg.preprocess.min_points:
            return
        correcting = False
        # right after an accepted loop closure the estimate here is already corrected: a local match
        # (searching only if it looks bad) suffices, and one loop closure per search keeps it anchored
        tracking = i - self.last_loop_kf <= 2 * lc.every
        for j in cands:
            target = self._loop_target(j, i)
            if target is None:
                continue
            predicted = se2.between(poses[j], poses[i])
            self.stats.loops_tried += 1
            matcher = self.loop_matcher if window <= lc.search_window_xy else \
                dataclasses.replace(self.loop_matcher, search_window_xy=window)
            match = self._match(source, target, predicted,
                                config=matcher, initial_search="auto" if tracking else "always")
            verdict = loop_closure.verify(match, predicted, travelled[i] - travelled[j], lc,
                                          self.cfg.edge_policy.degenerate_sigma if self.cfg.edge_policy.enabled
                                          else None)
            if not verdict.accepted:
                reason = verdict.reason.split(":")[0].split(" ")[0] if verdict.reason else "rejected"
                key = {"Mahalanobis": "gate", "inlier": "inlier_ratio"}.get(reason, verdict.reason)
                self.stats.loops_rejected[key] = self.stats.loops_rejected.get(key, 0) + 1
                self._failed[j] = float(travelled[i])
                continue
            self.stats.loops_accepted += 1
            self.graph.add_edge(j, i, se2.from_pose2(match.pose), verdict.covariance, "loop")
            self.loops.append((j, i))
            self.last_loop_kf = i
            self._since_opt += 1
            # a loop that disagrees clearly with the estimate will move the graph: re-optimise now so that
            # the next candidates are searched (locally, when tracking) around the corrected estimate
            d = se2.between(predicted, se2.from_pose2(match.pose))
            correcting |= bool(np.hypot(d[0], d[1]) > lc.reoptimize_xy or abs(np.degrees(d[2])) > lc.reoptimize_deg)
            if tracking:
                break
        if correcting or self._since_opt >= lc.optimize_every:
            self._reoptimize()

    def _loop_target(self, j: int, i: int):
        """The prepared submap around old keyframe j (in j's frame), or None if it has too few points."""
        from .frontend.correspondences import prepare_target

        n = self.cfg.loop_closure.submap_keyframes
        key = (max(0, j - n), min(i, j + n + 1), j)
        if key not in self._loop_targets:
            pts = self._submap(range(key[0], key[1]), j)
            # normals depend only on the normal_* settings, which every loop matcher shares
            self._loop_targets[key] = prepare_target(pts, self.loop_matcher) \
                if len(pts) >= self.cfg.preprocess.min_points else None
        return self._loop_targets[key]

    def _reoptimize(self) -> None:
        t0 = time.perf_counter()
        try:
            res = optimize(self.graph, dataclasses.replace(self.cfg.backend, optimizer="lm"))
        except BackendError:
            return  # keep the front-end estimate; the final optimisation reports the problem
        self.est = [p for p in res.poses]
        for k, p in zip(res.keys, res.poses):
            self.graph.nodes[k] = p
        self._since_opt = 0
        self._loop_targets.clear()
        self.stats.loop_optimizations += 1
        self._build_target()
        self.stats.timings["optimization"] += time.perf_counter() - t0


def run_scans(scans: Iterable, config: PipelineConfig, progress=None, source: str = "") -> RunResult:
    """Run the pipeline on an iterable of :class:`~rsm_graph.io.scan.Scan` (see :func:`run_pipeline`)."""
    t_start = time.perf_counter()
    tracker = _Tracker(config)
    it = iter(scans)
    while True:
        t0 = time.perf_counter()
        try:
            scan = next(it)
        except StopIteration:
            break
        tracker.stats.timings["read"] += time.perf_counter() - t0
        tracker.add_scan(scan)
        if progress is not None:
            progress.update(1)
    if progress is not None:
        progress.close()
    return _finish(tracker, config, source, t_start)


def run_pipeline(log_path, config: PipelineConfig | None = None, progress: bool = True) -> RunResult:
    """Run the whole pipeline on a log file (CARMEN, ROS bag, …) and return the result (nothing written)."""
    from .io.scans import count_scans, read_scans
    from .progress import Progress

    config = config or PipelineConfig()
    s = config.sensor
    bar = None
    if progress:
        bar = Progress(count_scans(log_path, s.scan_topic) or None, label="rsm-graph run", unit="scans")
    scans = read_scans(log_path, scan_topic=s.scan_topic, odom_topic=s.odom_topic,
                       beam_spacing_deg=s.beam_spacing_deg, range_max=s.range_max, check_stamps=s.check_stamps)
    return run_scans(scans, config, bar, source=str(log_path))


# ---- after the last scan ---------------------------------------------------------------------------

def _finish(tracker: _Tracker, config: PipelineConfig, source: str, t_start: float) -> RunResult:
    st = tracker.stats
    if len(tracker.kfs) < 2:
        n, usable = len(tracker.stamps), len(tracker.stamps) - st.skipped_scans
        if usable < 2:
            why = f"{usable} with at least {config.preprocess.min_points} usable points"
        else:
            k = config.keyframes
            why = (f"{usable} with at least {config.preprocess.min_points} usable points, but they make only "
                   f"{len(tracker.kfs)} keyframe: the sensor hardly moves (a keyframe needs {k.distance:g} m"
                   + (f", {k.angle:g} deg or {k.time:g} s" if k.time > 0 else f" or {k.angle:g} deg")
                   + " since the last; keyframes.* in the config)")
        raise RsmError(f"{source or 'log'}: too short to match: {n} scans, {why}")
    t0 = time.perf_counter()
    fallback, removed, res = None, 0, None
    conflicting = _remove_conflicting_loops(tracker, config)
    try:
        res = optimize(tracker.graph, config.backend)
        removed = _remove_bad_loops(tracker, res, config)
        if removed:
            # from the optimum just found, where the removed loop closures had little weight left: the
            # graduated steps (needed from the front-end estimate) would only wander off and back
            res = optimize(tracker.graph, dataclasses.replace(config.backend, graduated=False), res.poses)
        kf_poses = res.poses
    except BackendError as exc:
        if not config.backend.fallback_to_initial:
            raise
        fallback = f"{exc}; kept the front-end estimate"
        kf_poses = np.array([tracker.graph.nodes[k] for k in sorted(tracker.graph.nodes)])
    st.timings["optimization"] += time.perf_counter() - t0
    t0 = time.perf_counter()
    poses = _scan_poses(tracker, kf_poses)
    st.timings["poses"] = time.perf_counter() - t0
    st.timings["total"] = time.perf_counter() - t_start
    loops = tuple((e.i, e.j) for e in tracker.graph.edges if e.kind == "loop")
    torn = torn_intervals(tracker.graph, sorted(tracker.graph.nodes), kf_poses,
                          loop_closure.gate_threshold(config.loop_closure))
    report = _report(tracker, config, res, fallback, removed, loops, source, torn, conflicting)
    kf_idx = np.array([kf.scan_index for kf in tracker.kfs])
    return RunResult(np.array(tracker.stamps), poses, np.array([kf.stamp for kf in tracker.kfs]), kf_poses,
                     kf_idx, tracker.graph, report, loops, tuple(kf.scan for kf in tracker.kfs), config)


def _remove_conflicting_loops(tracker: _Tracker, config: PipelineConfig) -> int:
    """Remove loop closures that contradict another one nearby (backend/consistency.py) → how many."""
    lc = config.loop_closure
    if lc.conflict_path <= 0:
        return 0
    g = tracker.graph
    bad = conflicting_loops(g, chain_poses(g, len(tracker.kfs)), np.asarray(tracker.travelled), lc)
    g.edges = [e for n, e in enumerate(g.edges) if n not in bad]
    return len(bad)


def _remove_bad_loops(tracker: _Tracker, res, config: PipelineConfig) -> int:
    """Drop loop edges that still disagree with the optimum beyond the χ² gate (a posteriori check)."""
    from .backend.graph import whitened_chi2

    thr = loop_closure.gate_threshold(config.loop_closure)
    index = {k: n for n, k in enumerate(res.keys)}
    keep, removed = [], 0
    for n, e in enumerate(tracker.graph.edges):
        bad = e.kind == "loop" and whitened_chi2(e, res.poses[index[e.i]], res.poses[index[e.j]]) > thr
        if res.factor_weights is not None and e.kind == "loop":
            bad = bad or res.factor_weights[n + 1] < 0.5  # GNC's verdict (factor 0 is the prior)
        if bad:
            removed += 1
        else:
            keep.append(e)
    tracker.graph.edges = keep
    return removed


def _scan_poses(tracker: _Tracker, kf_poses: np.ndarray) -> np.ndarray:
    """A pose for every scan: keyframe ∘ match, else odometry interpolated between optimised keyframes."""
    n = len(tracker.stamps)
    out = np.empty((n, 3))
    kfs = tracker.kfs
    for s in range(n):
        a = tracker.scan_kf[s]
        rel = tracker.scan_rel[s]
        odom = tracker.scan_odom[s]
        if a < 0:  # before the first usable scan: odometry back from keyframe 0
            a = 0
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
            alpha = (tracker.stamps[s] - kfs[a].stamp) / span if span > 0 else 0.0
            out[s] = odometry_interpolate(kf_poses[a], kf_poses[b], kfs[a].odom, kfs[b].odom, odom, alpha)
        else:
            out[s] = se2.compose(kf_poses[a], se2.between(kfs[a].odom, odom))
    return out


def fuse(match_rel, match_cov, odom_rel, odom_cov, gate: float = 16.27) -> np.ndarray:
    """Information-weighted combination of a non-keyframe's match and its odometry (both kf_T_scan).

    The single-node version of what the graph does for keyframes: where the match is weak (a degenerate
    corridor match, inflated along its weak direction) odometry fills in; where it is confident it wins.
    Odometry that disagrees beyond the χ² ``gate`` (3 dof, 99.9 %) is a gross error and is ignored.
    """
    d = se2.log(se2.between(match_rel, odom_rel))  # odometry in the match's tangent space
    s = match_cov + odom_cov
    if not d @ np.linalg.solve(s, d) <= gate:
        return np.asarray(match_rel, dtype=float)
    gain = match_cov @ np.linalg.inv(s)  # Kalman gain of the odometry "measurement"
    return se2.compose(match_rel, se2.exp(gain @ d))


def odometry_interpolate(est_a, est_b, odom_a, odom_b, odom_s, alpha: float) -> np.ndarray:
    """Pose of a scan between keyframes a and b from odometry, bent to fit the optimised keyframes.

    The correction C = (est_a⁻¹ est_b)(odom_a⁻¹ odom_b)⁻¹ (expressed in a's frame) is applied in the
    fraction ``alpha`` ∈ [0, 1] of the interval: est_a ∘ Exp(α Log C) ∘ odom_a⁻¹ odom_s. At α = 0 this is
    est_a, and at the odometry of b with α = 1 exactly est_b.
    """
    c = se2.compose(se2.between(est_a, est_b), se2.inverse(se2.between(odom_a, odom_b)))
    return se2.compose(est_a, se2.compose(se2.exp(alpha * se2.log(c)), se2.between(odom_a, odom_s)))


def _histogram(values, bins) -> dict:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    counts, edges = np.histogram(v, bins=bins)
    return {"bin_edges": [float(e) for e in edges], "counts": [int(c) for c in counts]}


def _report(tracker: _Tracker, config: PipelineConfig, res, fallback, removed, loops, source, torn,
            conflicting) -> dict:
    st = tracker.stats
    g = tracker.graph
    cond = np.log10(np.maximum(np.asarray(st.condition_numbers, dtype=float), 1.0))
    loop_stamps = [[tracker.kfs[j].stamp, tracker.kfs[i].stamp] for j, i in loops]
    return {
        "log": source,
        "scans": len(tracker.stamps),
        "keyframes": len(tracker.kfs),
        "duration_s": float(tracker.stamps[-1] - tracker.stamps[0]) if tracker.stamps else 0.0,
        "skipped_scans": st.skipped_scans,
        "edges": {
            "match": g.count("match"), "odometry": g.count("odometry"), "loop": g.count("loop"),
            "keyframe_matches": {"kept": st.actions["keep"], "dropped": st.actions["drop"],
                                 "inflated": st.actions["inflate"], "degenerate": st.actions["degenerate"]},
            "nonkeyframe_matches": {"kept": st.nonkeyframe_actions["keep"], "dropped": st.nonkeyframe_actions["drop"],
                                    "inflated": st.nonkeyframe_actions["inflate"],
                                    "degenerate": st.nonkeyframe_actions["degenerate"]},
        },
        "inlier_ratio_histogram": _histogram(st.inlier_ratios, np.linspace(0, 1, 11)),
        "log10_condition_number_histogram": _histogram(cond, np.arange(0, 7)),
        "loop_closures": {"tried": st.loops_tried, "accepted": st.loops_accepted,
                          "rejected": dict(sorted(st.loops_rejected.items())),
                          "removed_conflicting": conflicting, "removed_after_optimization": removed,
                          "kept": len(loops),
                          "intermediate_optimizations": st.loop_optimizations, "stamp_pairs": loop_stamps},
        "backend": {"optimizer": config.backend.optimizer, "kernel": config.backend.kernel,
                    "iterations": None if res is None else res.iterations,
                    "initial_error": None if res is None else res.initial_error,
                    "final_error": None if res is None else res.final_error,
                    "fallback": fallback},
        # see backend/consistency.py: where conflicting loop closures made the trajectory jump
        "torn_intervals": [{"keyframes": [t.i, t.j], "stamp": tracker.kfs[t.j].stamp, "chi2": t.chi2,
                            "translation_m": round(t.translation_m, 4), "rotation_deg": round(t.rotation_deg, 3)}
                           for t in torn],
        "timings_s": {k: round(v, 4) for k, v in st.timings.items()},
        "config": to_dict(config),
    }


def write_outputs(result: RunResult, out_dir, notes: list | None = None, inputs=()) -> Path:
    """Write every output file into ``out_dir`` atomically (the folder appears complete or not at all);
    warnings (an adapted map, an optional file not written) are appended to ``notes``; ``inputs`` are
    paths the folder must not hold (see :func:`rsm_graph.atomic.check_replaceable`)."""
    from .report import write_all

    return write_all(result, out_dir, notes=notes, inputs=inputs)
