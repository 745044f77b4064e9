"""The SLAM pipeline: a scan log in, a pose for every scan (plus graph, map and report) out.

    log → scans → tracking (preprocess, match against the local map, keyframes, sequential edges)
        → loop closures (while tracking) → final optimisation → a pose for every scan → outputs

Poses are NumPy (x, y, θ) arrays of the *laser* frame in the world (world_T_laser) everywhere outside the
back end's GTSAM calls. The stages: :mod:`.io.scans` reads the log, :class:`.tracking.tracker.Tracker`
tracks, :class:`.backend.loop_closer.LoopCloser` closes loops and solves the graph,
:mod:`.tracking.trajectory` gives every scan its pose, :mod:`.outputs` writes the folder.
"""
from __future__ import annotations

import dataclasses
import os
from typing import Iterable

import numpy as np

from .backend.loop_closer import LoopCloser
from .config import PipelineConfig, load_config  # noqa: F401  (load_config: part of the public API)
from .errors import RsmError
from .result import RunResult, build_report
from .stopwatch import Stopwatch, now
from .tracking.dynamics import counts, label_scans
from .tracking.tracker import Tracker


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


def run_scans(scans: Iterable, config: PipelineConfig, progress=None, source: str = "") -> RunResult:
    """Run the pipeline on an iterable of :class:`~rsm_graph.io.scan.Scan` (see :func:`run_pipeline`);
    the sensor facts of ``config.sensor`` replace those the scans were read with."""
    from .io.scans import with_sensor_facts

    scans = with_sensor_facts(scans, config.sensor.laser_offset, config.sensor.scan_duration)
    timings = Stopwatch()
    t_start = now()
    tracker = Tracker(config)
    closer = loop_closer(tracker, config)
    try:
        return _run(scans, tracker, closer, config, progress, source, timings, t_start)
    finally:
        closer.close()


def resolved_workers(workers: int | None) -> int:
    """The worker count a config's ``workers`` stands for (None: the cores this process may use)."""
    if workers is not None:
        return int(workers)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on every platform
        return max(1, os.cpu_count() or 1)


def _run(scans, tracker, closer, config, progress, source, timings, t_start) -> RunResult:
    if resolved_workers(config.workers) > 1:
        from .io.prefetch import prefetch

        scans = prefetch(scans)
    kept = []  # every scan, for the dynamic labels (of every scan, or of the map's keyframes)
    labelling = config.dynamics.labels or _map_labelled(config)
    for scan in _timed(scans, timings):
        if labelling:
            kept.append(scan)
        keyframe = tracker.add_scan(scan)
        if keyframe is not None and closer.due(keyframe):
            t0 = now()
            moved = closer.search(keyframe, tracker)
            if moved is not None:
                tracker.set_poses(moved)
            timings.add("loop_closure", t0)
        if progress is not None:
            progress.update(1)
    if progress is not None:
        progress.close()
    if len(tracker.keyframes) < 2:
        raise RsmError(f"{source or 'log'}: too short to match: {_too_short(tracker, config)}")
    t0 = now()
    solution = closer.solve(tracker.travelled)
    timings.add("optimization", t0)
    t0 = now()
    poses = tracker.scan_poses(solution.poses)
    timings.add("poses", t0)
    kfs = tracker.keyframes
    labels, map_labels = _labels(config, kept, poses, [kf.scan_index for kf in kfs], timings, closer.pool.calls) \
        if labelling else (None, None)
    t0 = now()
    marginals, note = _marginals(tracker.graph, solution.poses)
    covariances = None if marginals is None else marginals.covariances("world")
    timings.add("covariances", t0)
    timings.add("total", t_start)
    report = build_report(tracker, closer, solution, config, source, timings, marginals)
    if note:
        report = dataclasses.replace(report, warnings=tuple(report.warnings) + (note,))
    if labels is not None:
        report = dataclasses.replace(report, dynamic_labels=counts(kept, labels))
    return RunResult(np.array(tracker.scans.stamps), poses, np.array([kf.stamp for kf in kfs]), solution.poses,
                     np.array([kf.scan_index for kf in kfs]), tracker.graph, report, closer.kept(),
                     tuple(kf.scan for kf in kfs), config, labels, covariances,
                     tuple(tracker.stats.keyframe_matches), map_labels)


def _marginals(graph, poses):
    """(the final graph's GraphMarginals at the optimum, None), or (None, why not) for an indeterminant graph."""
    from .backend.marginals import GraphMarginals

    try:
        return GraphMarginals(graph, poses), None
    except RuntimeError as exc:
        return None, f"keyframes_covariance.txt not written: the graph's marginals are undefined ({exc})"


def _map_labelled(config) -> bool:
    """Whether the run's grid (map.pgm, trajectory.png) is drawn from the static returns."""
    return config.dynamics.static_map and (config.output.map or config.output.png)


def _labels(config, scans, poses, keyframe_scans, timings, calls=None):
    """(labels of every scan or None, labels of the keyframes for the static map or None), timed;
    ``calls`` shares the work with the loop closer's helper processes (the same labels)."""
    t0 = now()
    d, persistence = config.dynamics, config.matcher.persistence
    labels = map_labels = None
    if d.labels:
        labels = tuple(label_scans(scans, poses, persistence, d.window, d.stride, calls=calls))
    if _map_labelled(config):
        map_labels = tuple(labels[i] for i in keyframe_scans) if labels is not None else \
            tuple(label_scans(scans, poses, persistence, d.window, d.stride, only=keyframe_scans, calls=calls))
    timings.add("labels", t0)
    return labels, map_labels


def loop_closer(tracker: Tracker, config: PipelineConfig) -> LoopCloser:
    """The run's loop closer, adding to the tracker's graph."""
    ep = config.edge_policy
    return LoopCloser(tracker.graph, config.loop_closure, config.matcher, config.backend,
                      ep.degenerate_sigma if ep.enabled else None, config.preprocess.min_points,
                      tracker.map_keyframes, workers=resolved_workers(config.workers))


def write_outputs(result: RunResult, out_dir, notes: list | None = None, inputs=()):
    """Write every output file into ``out_dir`` atomically (the folder appears complete or not at all);
    warnings (an adapted map, an optional file not written) are appended to ``notes``; ``inputs`` are
    paths the folder must not hold (see :func:`rsm_graph.atomic.check_replaceable`)."""
    from .outputs import write_all

    return write_all(result, out_dir, notes=notes, inputs=inputs)


def _too_short(tracker: Tracker, config: PipelineConfig) -> str:
    """Why a log gave fewer than two keyframes: too few usable scans, or a sensor that hardly moves."""
    n = len(tracker.scans)
    usable = n - tracker.stats.skipped_scans
    if usable < 2:
        return f"{n} scans, {usable} with at least {config.preprocess.min_points} usable points"
    k = config.keyframes
    return (f"{n} scans, {usable} with at least {config.preprocess.min_points} usable points, but they make "
            f"only {len(tracker.keyframes)} keyframe: the sensor hardly moves (a keyframe needs {k.distance:g} m"
            + (f", {k.angle:g} deg or {k.time:g} s" if k.time > 0 else f" or {k.angle:g} deg")
            + " since the last; keyframes.* in the config)")


def _timed(scans: Iterable, timings: Stopwatch):
    """The scans, with the time spent reading them added to stage ``read``."""
    it = iter(scans)
    while True:
        t0 = now()
        try:
            scan = next(it)
        except StopIteration:
            return
        timings.add("read", t0)
        yield scan
