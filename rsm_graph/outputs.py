"""The output folder of a run: trajectory.tum, keyframes.tum, keyframes_covariance.txt (see
:mod:`.io.covariance`), graph.g2o, labels.npz (dynamic beams, see :mod:`.io.labels`), map.pgm/.yaml,
trajectory.png, report.json, report.html (see :mod:`.io.html_report`) — assembled in a temporary folder that replaces the target only when everything
is written."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .atomic import atomic_directory, write_json
from .stopwatch import now


def graph_for_g2o(result):
    """The run's pose graph with the optimised keyframe poses as its nodes (the graph holds the initial ones)."""
    from .graph import PoseGraph

    keys = sorted(result.graph.nodes)
    nodes = {k: np.asarray(p, dtype=float) for k, p in zip(keys, result.keyframe_poses)}
    return PoseGraph(nodes=nodes, edges=list(result.graph.edges))


def write_all(result, out_dir, notes: list | None = None, inputs=()) -> Path:
    """Write the run's outputs into ``out_dir`` as one atomic folder.

    The trajectory, keyframes, graph and report are the run; the map and the PNG are optional: a map too
    large for memory adapts (:func:`~rsm_graph.io.occupancy.plan_grid`), and if an optional file still
    cannot be written the others are written anyway. Either departure is a warning appended to ``notes``
    and listed in report.json (``warnings``, ``missing_outputs``)."""
    from .io.g2o import write_g2o
    from .io.tum import write_tum

    out_dir = Path(out_dir)
    t0 = now()
    warnings, missing = [], []
    with atomic_directory(out_dir, command="run", inputs=inputs) as tmp:
        write_tum(tmp / "trajectory.tum", result.stamps, result.poses)
        write_tum(tmp / "keyframes.tum", result.keyframe_stamps, result.keyframe_poses)
        if result.keyframe_covariances is not None:
            from .io.covariance import write_covariances

            write_covariances(tmp / "keyframes_covariance.txt", result.keyframe_stamps, result.keyframe_covariances)
        write_g2o(tmp / "graph.g2o", graph_for_g2o(result))
        if result.labels is not None:
            from .atomic import write_bytes
            from .io.labels import labels_bytes

            write_bytes(tmp / "labels.npz", labels_bytes(result.stamps, result.labels))
        _write_optional(result, tmp, warnings, missing)
        report = result.report
        wall, cpu = now()
        report = dataclasses.replace(report, timings_s=dict(report.timings_s, outputs=round(wall - t0[0], 4)),
                                     cpu_s=dict(report.cpu_s, outputs=round(cpu - t0[1], 4)),
                                     warnings=tuple(report.warnings) + tuple(warnings),
                                     missing_outputs=tuple(missing))
        write_json(tmp / "report.json", report.to_dict())
    if notes is not None:
        notes.extend(warnings)
    return out_dir


def run_grid(result):
    """The run's occupancy grid (from the keyframes) and the note of its plan (empty if as configured)."""
    return keyframe_grid(result.keyframe_poses, list(result.keyframe_scans), result.keyframe_labels, result.config)


def keyframe_grid(poses, scans, labels, config):
    """(occupancy grid, note of its plan) of keyframe scans at laser ``poses``: static returns only, where
    ``labels`` (per scan a dynamic-beam mask or None; None for all) mark moving bodies, and the change rule
    of ``config`` (a PipelineConfig) when its static map is on. One run's keyframes, or several sessions'
    in a common frame, in the order they were recorded (the change rule reads the scans as a sequence)."""
    from .io.clearing import grid_options
    from .io.occupancy import build_grid, plan_grid

    # keyframe poses are laser poses: the grid must not apply the laser offset again
    masks = None
    if labels is not None:
        # dynamic returns mark nothing occupied (their rays still clear what they cross)
        masks = [None if d is None else ~d for d in labels]
    plan = plan_grid(poses, scans, resolution=config.output.map_resolution, frame="laser")
    clearing = grid_options(config, plan.resolution) if config.dynamics.static_map else {}
    grid = build_grid(poses, scans, resolution=plan.resolution, frame="laser",
                      max_range=plan.max_range, hit_masks=masks, **clearing)
    return grid, plan.note


def _write_optional(result, tmp: Path, warnings: list, missing: list) -> None:
    """map.pgm/.yaml, trajectory.png and report.html: what cannot be written is added to ``missing`` and
    ``warnings``."""
    out = result.config.output
    grid = None
    if out.map or out.png or out.html:
        try:
            grid, note = run_grid(result)
            if note:
                warnings.append(note)
        except (MemoryError, ValueError, OSError) as exc:
            if out.map:
                missing += [{"file": n, "reason": str(exc)} for n in ("map.pgm", "map.yaml")]
                warnings.append(f"map.pgm and map.yaml not written: {exc}")
        if out.map and grid is not None:
            from .io.mapfile import write_map

            try:
                write_map(grid, tmp / "map.pgm", tmp / "map.yaml")
            except OSError as exc:
                missing += [{"file": n, "reason": str(exc)} for n in ("map.pgm", "map.yaml")]
                warnings.append(f"map.pgm and map.yaml not written: {exc}")
    if out.png:
        from .io.plot import plot_trajectory_png

        kf = result.keyframe_poses
        try:
            plot_trajectory_png(tmp / "trajectory.png", grid=grid, trajectories={"estimate": result.poses},
                                loop_closures=[(kf[j, :2], kf[i, :2]) for j, i in result.loop_closures],
                                title=Path(result.report.log or "run").name, ellipses=position_ellipses(result))
        except (MemoryError, ValueError, OSError) as exc:
            missing.append({"file": "trajectory.png", "reason": str(exc)})
            warnings.append(f"trajectory.png not written: {exc}")
    if out.html:
        from .io.html_report import write_report_html

        try:
            write_report_html(tmp / "report.html", result, grid)
        except (MemoryError, ValueError, OSError) as exc:
            missing.append({"file": "report.html", "reason": str(exc)})
            warnings.append(f"report.html not written: {exc}")


def position_ellipses(result, most: int = 60):
    """((x, y), 2x2 position covariance) of up to ``most`` keyframes evenly along the run, for the PNG."""
    cov = result.keyframe_covariances
    if cov is None or len(cov) < 2:
        return None
    pick = np.unique(np.linspace(1, len(cov) - 1, min(most, len(cov) - 1)).round().astype(int))
    return [(result.keyframe_poses[k, :2], cov[k, :2, :2]) for k in pick]
