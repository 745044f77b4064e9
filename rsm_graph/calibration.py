"""Beam-spacing self-calibration: which angular spacing makes the log's scan matching consistent.

A log states its beam spacing (ROS ``angle_increment``; CARMEN lines carry none, and the convention for
180 beams over 180° is ambiguous). A spacing off by (1+ε) stretches every scan's bearings. Scan matching
cannot see that in its residuals, but each match then carries a small systematic error, and the
odometry-only chain (loop closures off) drifts far more than it should. On the Freiburg logs
(benchmarks/calibrate.py): fr079 drifts 0.27–0.37 m over 300 s at its stored spacing and 0.25 % above
it, 1.16 m at 0.5 % below and 1.4–1.8 m at ±1 %; mit-csail, 361 beams at exactly 0.5°, comes out at
0.49977°.

So the estimate needs no ground truth, only the log:

1. run the full pipeline (loop closures on) once with the configured spacing: the reference;
2. run odometry-only at spacing × s for a grid of scales s, and measure each run's drift against the
   reference (mean translation error of the relative pose over windows of ``span`` seconds); these runs
   keep the short local map of the loop-closed mode (``submap.keyframes``) so that per-match errors
   accumulate;
3. refine around the best grid scale and take the vertex of the parabola through the best three.

The loop closures keep the reference's long-range geometry right even where its spacing is off, so one
reference run at the configured spacing suffices: on a simulated log whose stated spacing is 1 % too
wide, the reference run at that wrong spacing still puts the least drift at the true one
(tests/test_calibration.py). Single events (one dropped match, a torn reference) can move the drift as
much as the spacing does; more than one entry in ``minima_deg`` says so.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .errors import RsmError, UsageError
from .metrics import relative_errors


def scale_grid(range_pct: float = 2.0, step_pct: float = 0.5) -> tuple[float, ...]:
    """Relative scales 1 ± range in steps (both in percent), e.g. 0.98, 0.985, ..., 1.02."""
    if not (step_pct > 0 and range_pct >= step_pct):
        raise UsageError(f"scale grid: need 0 < step ({step_pct:g} %) <= range ({range_pct:g} %)")
    n = int(round(range_pct / step_pct))
    return tuple(1.0 + step_pct / 100.0 * k for k in range(-n, n + 1))


#: coarse grid of relative scales (±2 % in 0.5 % steps), refined by ± half a step around the best
COARSE_SCALES = scale_grid()


@dataclass(frozen=True)
class DriftPoint:
    scale: float  # spacing / configured spacing
    spacing_deg: float
    drift_m: float  # mean translation error over windows of span seconds, against the reference
    drift_deg: float


@dataclass(frozen=True)
class SpacingCalibration:
    configured_deg: float  # the spacing the runs were scaled from (stored in the log, or the config's)
    estimate_deg: float
    scale: float  # estimate / configured
    span_s: float
    points: tuple[DriftPoint, ...]  # every evaluated scale, sorted by scale
    at_edge: bool  # the best scale is the grid's first or last one: the true spacing may lie beyond it
    #: spacings where the drift curve has a local minimum; more than one: discrete events (a dropped
    #: match, a torn reference) move the drift as much as the spacing does, so the estimate is uncertain
    #: by about their spread
    minima_deg: tuple[float, ...]

    @property
    def drift_ratio(self) -> float:
        """Drift at the configured spacing over drift at the best evaluated scale."""
        at = {round(p.scale, 9): p.drift_m for p in self.points}
        return at.get(1.0, float("nan")) / min(p.drift_m for p in self.points)


def window_drift(ref_stamps, ref_poses, stamps, poses, span: float, stride: int = 5) -> tuple[float, float]:
    """Mean |translation| (m) and |rotation| (deg) of ref(i→j)⁻¹ ∘ est(i→j) over windows [t_i, t_i + span].

    Both trajectories have one pose per scan at the same stamps (two runs of one log)."""
    ref_stamps = np.asarray(ref_stamps, float)
    if len(ref_stamps) != len(stamps) or not np.allclose(ref_stamps, stamps, atol=1e-6, rtol=0.0):
        raise ValueError("window_drift: the two trajectories must have the same stamps")
    i = np.arange(0, len(ref_stamps), max(1, stride))
    j = np.searchsorted(ref_stamps, ref_stamps[i] + span)
    keep = j < len(ref_stamps)
    i, j = i[keep], j[keep]
    if not len(i):
        raise UsageError(f"window_drift: the log is shorter than the span ({span:g} s)")
    t, r = relative_errors(np.asarray(poses, float), np.asarray(ref_poses, float), i, j)
    return float(np.mean(t)), float(np.mean(r))


def parabola_vertex(xs: Sequence[float], ys: Sequence[float]) -> float:
    """argmin of the parabola through the lowest point and its two neighbours (xs sorted ascending);
    the lowest point itself when it is at an end or the three are not convex."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    k = int(np.argmin(ys))
    if k == 0 or k == len(xs) - 1:
        return float(xs[k])
    x0, x1, x2 = xs[k - 1:k + 2]
    y0, y1, y2 = ys[k - 1:k + 2]
    denom = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom
    b = (x2 ** 2 * (y0 - y1) + x1 ** 2 * (y2 - y0) + x0 ** 2 * (y1 - y2)) / denom
    if a <= 0:
        return float(x1)
    return float(np.clip(-b / (2 * a), x0, x2))


def search_scales(evaluate: Callable[[Sequence[float]], Sequence[float]],
                  coarse: Sequence[float] = COARSE_SCALES) -> tuple[float, dict[float, float]]:
    """Coarse grid, then ± half a step around the best, then the parabola vertex of the best three.

    ``evaluate(scales) -> drifts`` is called twice (a batch each, so it can run them in parallel).
    → (best scale, {scale: drift} of every evaluated scale)."""
    coarse = sorted(coarse)
    seen = dict(zip(coarse, evaluate(coarse)))
    best = min(seen, key=seen.get)
    half = (coarse[1] - coarse[0]) / 2 if len(coarse) > 1 else 0.0
    refine = [s for s in (best - half, best + half) if half and coarse[0] <= s <= coarse[-1]]
    seen.update(zip(refine, evaluate(refine)))
    xs = sorted(seen)
    return parabola_vertex(xs, [seen[x] for x in xs]), seen


def stored_spacing_deg(log_path, config) -> float:
    """The beam spacing the pipeline would use for this log: the config's, else the first scan's."""
    from .io.scans import read_scans

    s = config.sensor
    if s.beam_spacing_deg is not None:
        return float(s.beam_spacing_deg)
    for scan in read_scans(log_path, scan_topic=s.scan_topic, odom_topic=s.odom_topic,
                           range_max=s.range_max, check_stamps=s.check_stamps):
        if len(scan.angles) >= 2:
            return float(np.degrees((scan.angles[-1] - scan.angles[0]) / (len(scan.angles) - 1)))
    raise RsmError(f"{log_path}: no scan with two or more beams")


def _odometry_only(config, spacing_deg: float):
    # the short local map of the loop-closed mode, not the long one odometry-only runs get by default:
    # the long map keeps the chain from accumulating per-match errors, and accumulating them is what makes
    # the drift a sensitive test of the spacing (on the simulated test log the long map puts the estimate
    # at 1.0030° where the true spacing is 1°; the short one within 0.002°)
    return dataclasses.replace(
        config, sensor=dataclasses.replace(config.sensor, beam_spacing_deg=float(spacing_deg)),
        loop_closure=dataclasses.replace(config.loop_closure, enabled=False),
        submap=dataclasses.replace(config.submap, keyframes_without_loops=config.submap.keyframes))


def _run_one(args):
    log_path, config = args
    from .pipeline import run_pipeline

    res = run_pipeline(log_path, config, progress=False)
    return res.stamps, res.poses


def calibrate_beam_spacing(log_path, config, workers: int = 1, span: float | None = None,
                           coarse: Sequence[float] = COARSE_SCALES, report=None,
                           progress: bool = False) -> SpacingCalibration:
    """Estimate the log's beam spacing (module docstring). ``report(str)`` gets a line per finished run;
    ``progress`` shows a progress bar for the reference run; ``span`` defaults to min(300 s, a third of
    the log)."""
    from .pipeline import run_pipeline

    if not config.loop_closure.enabled:
        raise RsmError("calibration needs loop closures (loop_closure.enabled: true): the loop-closed run is "
                       "the reference the odometry-only runs are measured against")
    say = report or (lambda line: None)
    configured = stored_spacing_deg(log_path, config)
    ref = run_pipeline(log_path, dataclasses.replace(
        config, sensor=dataclasses.replace(config.sensor, beam_spacing_deg=configured)), progress=progress)
    n_loops = len(ref.loop_closures)
    if n_loops == 0:
        raise RsmError(f"{log_path}: the reference run closed no loop, so it cannot tell drift from "
                       "geometry; calibrate on a log that revisits places")
    duration = float(ref.stamps[-1] - ref.stamps[0])
    span = float(span if span is not None else min(300.0, duration / 3))
    say(f"reference: {len(ref.stamps)} scans, {n_loops} loop closures, spacing {configured:.5f}°; "
        f"drift over {span:.0f} s windows")

    drifts: dict[float, tuple[float, float]] = {}

    def evaluate(scales):
        jobs = [(log_path, _odometry_only(config, configured * s)) for s in scales]
        if workers > 1 and len(jobs) > 1:
            from .workers import spawn_pool

            pool = spawn_pool(min(workers, len(jobs)))
            try:
                runs = pool.map(_run_one, jobs)
            finally:
                pool.terminate()  # an error or Ctrl-C here must not wait for the other runs to finish
                pool.join()
        else:
            runs = [_run_one(j) for j in jobs]
        out = []
        for s, (stamps, poses) in zip(scales, runs):
            d = window_drift(ref.stamps, ref.poses, stamps, poses, span)
            drifts[s] = d
            say(f"  spacing {configured * s:.5f}° ({(s - 1) * 100:+.2f} %): drift {d[0]:.3f} m, {d[1]:.2f}°")
            out.append(d[0])
        return out

    best, seen = search_scales(evaluate, coarse)
    points = tuple(DriftPoint(s, configured * s, *drifts[s]) for s in sorted(seen))
    lowest = min(seen, key=seen.get)
    return SpacingCalibration(configured, configured * best, best, span, points,
                              at_edge=lowest in (min(coarse), max(coarse)),
                              minima_deg=tuple(points[k].spacing_deg
                                               for k in local_minima([p.drift_m for p in points])))


def local_minima(values: Sequence[float]) -> list[int]:
    """Indices of points lower than both neighbours (an end: lower than its one neighbour)."""
    v = list(values)
    return [k for k in range(len(v))
            if (k == 0 or v[k] < v[k - 1]) and (k == len(v) - 1 or v[k] < v[k + 1])]
