"""The output folder of a run: trajectory.tum, keyframes.tum, graph.g2o, map.pgm/.yaml, trajectory.png,
report.json — assembled in a temporary folder that replaces the target only when everything is written."""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from .atomic import atomic_directory, write_text


def graph_for_g2o(result):
    """The run's pose graph with the optimised keyframe poses as its nodes (the graph holds the initial ones)."""
    from .graph import PoseGraph

    keys = sorted(result.graph.nodes)
    nodes = {k: np.asarray(p, dtype=float) for k, p in zip(keys, result.keyframe_poses)}
    return PoseGraph(nodes=nodes, edges=list(result.graph.edges))


def write_all(result, out_dir) -> Path:
    """Write every output file of ``result`` (a pipeline RunResult) into ``out_dir``."""
    from .io.g2o import write_g2o
    from .io.tum import write_tum

    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    with atomic_directory(out_dir) as tmp:
        write_tum(tmp / "trajectory.tum", result.stamps, result.poses)
        write_tum(tmp / "keyframes.tum", result.keyframe_stamps, result.keyframe_poses)
        write_g2o(tmp / "graph.g2o", graph_for_g2o(result))
        out = result.config.output
        grid = None
        if out.map or out.png:
            from .io.mapfile import write_map
            from .io.occupancy import build_grid

            # keyframe poses are laser poses: the grid must not apply the laser offset again
            grid = build_grid(result.keyframe_poses, list(result.keyframe_scans), resolution=out.map_resolution,
                              frame="laser")
            if out.map:
                write_map(grid, tmp / "map.pgm", tmp / "map.yaml")
        if out.png:
            from .io.plot import plot_trajectory_png

            kf = result.keyframe_poses
            plot_trajectory_png(tmp / "trajectory.png", grid=grid, trajectories={"estimate": result.poses},
                                loop_closures=[(kf[j, :2], kf[i, :2]) for j, i in result.loop_closures],
                                title=Path(result.report.log or "run").name)
        report = result.report
        report = dataclasses.replace(report, timings_s=dict(report.timings_s,
                                                            outputs=round(time.perf_counter() - t0, 4)))
        write_text(tmp / "report.json", report.to_json())
    return out_dir
