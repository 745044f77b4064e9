"""What a run returns: :class:`RunResult` (poses, graph, keyframes) and its typed :class:`RunReport`.

The report is what report.json holds (``RunReport.to_json``): counts of scans, keyframes and edges, what
the edge policy did to the matches, histograms of the match quality, the loop closures (with reason codes
for the rejected ones), the optimiser's outcome, torn intervals and timings. Code reads it by attribute.
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MatchCounts:
    """What the edge policy did with the matches (backend.edge_policy.ACTIONS)."""
    kept: int
    dropped: int
    inflated: int
    degenerate: int

    @classmethod
    def of(cls, actions: dict) -> "MatchCounts":
        return cls(actions["keep"], actions["drop"], actions["inflate"], actions["degenerate"])


@dataclass(frozen=True)
class EdgeCounts:
    match: int
    odometry: int
    loop: int
    keyframe_matches: MatchCounts
    nonkeyframe_matches: MatchCounts


@dataclass(frozen=True)
class Histogram:
    bin_edges: tuple
    counts: tuple

    @classmethod
    def of(cls, values, bins) -> "Histogram":
        v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
        counts, edges = np.histogram(v, bins=bins)
        return cls(tuple(float(e) for e in edges), tuple(int(c) for c in counts))


@dataclass(frozen=True)
class LoopClosureReport:
    tried: int
    accepted: int
    rejected: dict  # reason code (backend.loop_closure.REASONS) → count
    removed_conflicting: int
    removed_after_optimization: int
    kept: int
    intermediate_optimizations: int
    stamp_pairs: tuple  # ((stamp of the old keyframe, stamp of the new one), ...) of the kept ones
    attempts: tuple = ()  # of LoopAttempt: every verification, accepted or not


@dataclass(frozen=True)
class LoopAttempt:
    """One loop-closure verification: keyframes (old, new), the match's inlier ratio, the gate's χ² (None
    where the match failed before the gate) and "accepted" or the reason code (backend.loop_closure.REASONS)."""
    keyframes: tuple
    inlier_ratio: float | None
    chi2: float | None
    code: str

    @classmethod
    def of(cls, j, i, ratio, chi2, code) -> "LoopAttempt":
        def finite(x):
            return round(float(x), 4) if np.isfinite(x) else None
        return cls((int(j), int(i)), finite(ratio), finite(chi2), code)


@dataclass(frozen=True)
class BackendReport:
    optimizer: str
    kernel: str
    iterations: int | None
    initial_error: float | None
    final_error: float | None
    fallback: str | None  # why the front-end estimate was kept, or None


@dataclass(frozen=True)
class TornReport:
    """A keyframe interval the optimum tears apart (backend.consistency.TornInterval)."""
    keyframes: tuple
    stamp: float
    chi2: dict
    translation_m: float
    rotation_deg: float


@dataclass(frozen=True)
class JumpReport:
    """A keyframe step of the optimum that neither its odometry edge nor a match edge supports
    (backend.chain_check.UnsupportedJump)."""
    keyframes: tuple
    stamp: float
    odometry_chi2: float
    match_chi2: float | None
    translation_m: float
    rotation_deg: float


@dataclass(frozen=True)
class RunReport:
    log: str
    scans: int
    keyframes: int
    duration_s: float
    skipped_scans: int
    edges: EdgeCounts
    inlier_ratio_histogram: Histogram
    log10_condition_number_histogram: Histogram
    loop_closures: LoopClosureReport
    backend: BackendReport
    torn_intervals: tuple  # of TornReport
    unsupported_jumps: tuple  # of JumpReport
    motion_prior: dict  # tracking.decision.Choice.reason → how many scans were decided so
    timings_s: dict  # stage → wall-clock seconds
    cpu_s: dict  # stage → CPU seconds of this process (the same stages)
    config: dict  # the run's config as plain data
    skipped_malformed: int = 0  # records the reader skipped under --skip-bad
    skipped_examples: tuple = ()  # a few of them, "file:line: why"
    warnings: tuple = ()  # departures from the configured outputs (an adapted map, a file not written)
    missing_outputs: tuple = ()  # ({"file": name, "reason": why}, ...) optional files that could not be written
    dynamic_labels: dict | None = None  # {"scans", "valid_beams", "dynamic_beams"} of labels.npz (None: not labelled)
    logs: tuple = ()  # absolute paths of the log(s) read, in reading order (what `rsm-graph export` reads again)
    quality: object = None  # quality.QualityReport: the run judged by its own noise models

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"


@dataclass(frozen=True, eq=False)
class RunResult:
    stamps: np.ndarray  # (N,) every input scan
    poses: np.ndarray  # (N, 3) world_T_laser at each stamp
    keyframe_stamps: np.ndarray
    keyframe_poses: np.ndarray
    keyframe_indices: np.ndarray  # index of each keyframe in the scan stream
    graph: object  # backend.graph.PoseGraph
    report: RunReport
    loop_closures: tuple  # ((keyframe j, keyframe i), ...) accepted and kept
    keyframe_scans: tuple  # the keyframes' Scan objects (for the occupancy map)
    config: object  # config.PipelineConfig
    labels: tuple | None = None  # per scan a bool array over its beams: dynamic returns (None: not labelled)
    #: (K, 3, 3) marginal covariance of each keyframe pose, world axes (backend.marginals; None: not computed)
    keyframe_covariances: np.ndarray | None = None
    #: per keyframe after the first: (edge-policy action, inlier ratio, condition number) of its match
    keyframe_matches: tuple = ()
    #: per keyframe, the dynamic returns the map leaves out (None: the map keeps every return)
    keyframe_labels: tuple | None = None


def build_report(tracker, closer, solution, config, source: str, timings: dict, marginals=None) -> RunReport:
    """The report of a finished run from the tracker's and the loop closer's records (``marginals``: the
    final graph's backend.marginals.GraphMarginals at the optimum, for the quality section; None if undefined)."""
    from .config import to_dict
    from .quality import quality_report

    st, ls, g = tracker.stats, closer.stats, tracker.graph
    kfs, stamps = tracker.keyframes, tracker.scans.stamps
    ratios = st.inlier_ratios + ls.inlier_ratios
    cond = np.log10(np.maximum(np.asarray(st.condition_numbers + ls.condition_numbers, dtype=float), 1.0))
    loops = closer.kept()
    res = solution.result
    torn = closer.torn(solution.poses)
    jumps = _unsupported_jumps(g, solution.poses, config)
    wall, cpu = _stage_seconds(timings, st.clock, ls.clock)
    t0, c0 = time.perf_counter(), time.process_time()
    quality = quality_report(g, solution.poses, [kf.stamp for kf in kfs], [m[0] for m in st.keyframe_matches],
                             [kfs[t.j].stamp for t in torn], marginals)
    wall["quality"], cpu["quality"] = round(time.perf_counter() - t0, 4), round(time.process_time() - c0, 4)
    return RunReport(
        log=source, scans=len(stamps), keyframes=len(kfs),
        duration_s=float(stamps[-1] - stamps[0]) if stamps else 0.0,
        skipped_scans=st.skipped_scans,
        edges=EdgeCounts(g.count("match"), g.count("odometry"), g.count("loop"),
                         MatchCounts.of(st.actions), MatchCounts.of(st.nonkeyframe_actions)),
        inlier_ratio_histogram=Histogram.of(ratios, np.linspace(0, 1, 11)),
        log10_condition_number_histogram=Histogram.of(cond, np.arange(0, 7)),
        loop_closures=LoopClosureReport(
            ls.tried, ls.accepted, dict(sorted(ls.rejected.items())), solution.removed_conflicting,
            solution.removed_after_optimization, len(loops), ls.optimizations,
            tuple((kfs[j].stamp, kfs[i].stamp) for j, i in loops),
            tuple(LoopAttempt.of(*a) for a in ls.attempts)),
        backend=BackendReport(config.backend.optimizer, config.backend.kernel,
                              None if res is None else res.iterations, None if res is None else res.initial_error,
                              None if res is None else res.final_error, solution.fallback),
        # see backend/consistency.py: where conflicting loop closures made the trajectory jump
        torn_intervals=tuple(TornReport((t.i, t.j), kfs[t.j].stamp, t.chi2, round(t.translation_m, 4),
                                        round(t.rotation_deg, 3)) for t in torn),
        unsupported_jumps=tuple(JumpReport((u.i, u.j), kfs[u.j].stamp, u.odometry_chi2, u.match_chi2,
                                           round(u.translation_m, 4), round(u.rotation_deg, 3)) for u in jumps),
        motion_prior=dict(sorted(st.prior_choices.items())),
        timings_s=wall, cpu_s=cpu,
        config=to_dict(config),
        quality=quality)


def _stage_seconds(run, tracking, loops) -> tuple[dict, dict]:
    """(wall, CPU) seconds per stage from the pipeline's, the tracker's and the loop closer's stopwatches.
    The re-optimisations happen inside the loop-closure searches: they count as optimisation only."""
    out = []
    for clock in ("wall", "cpu"):
        r, t, lo = (getattr(s, clock) for s in (run, tracking, loops))
        reopt = lo.get("optimization", 0.0)
        d = dict(read=r.get("read", 0.0) + t.get("read", 0.0), matching=t.get("matching", 0.0),
                 loop_closure=r.get("loop_closure", 0.0) - reopt,
                 optimization=r.get("optimization", 0.0) + reopt, poses=r.get("poses", 0.0))
        d.update({k: r[k] for k in ("labels", "covariances", "total") if k in r})
        out.append({k: round(v, 4) for k, v in d.items()})
    return out[0], out[1]


def _unsupported_jumps(graph, poses, config):
    """Keyframe steps of the optimum nothing supports (see backend/chain_check.py), at the loop-closure gate."""
    from .backend.chain_check import unsupported_jumps
    from .backend.loop_closure import gate_threshold

    return unsupported_jumps(graph, sorted(graph.nodes), poses, gate_threshold(config.loop_closure))
