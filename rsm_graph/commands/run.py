"""`rsm-graph run LOG`: the whole pipeline on one log, outputs written atomically to a folder."""
from __future__ import annotations

HELP = "run the SLAM pipeline on a log (CARMEN / ROS bag): trajectory, graph, map and report"
DESCRIPTION = (
    "Match every scan against a local submap (odometry as the guess), build a GTSAM pose graph of the "
    "keyframes with robust scan-match, odometry and loop-closure edges, optimise it, and write "
    "trajectory.tum (every scan), keyframes.tum, graph.g2o, map.pgm/map.yaml, trajectory.png and "
    "report.json to the output folder. The folder appears complete or not at all.")


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help="input log: CARMEN .clf/.log(.gz), ROS1 .bag, ROS2 bag folder or .mcap")
    parser.add_argument("--config", metavar="FILE", default=None, help="YAML config (keys as in configs/default.yaml); "
                                                       "omitted keys keep their defaults")
    parser.add_argument("--out", metavar="DIR", default="rsm_out", help="output folder (replaced atomically)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args) -> int:
    import sys
    from pathlib import Path

    from ..atomic import check_replaceable
    from ..errors import InputError
    from ..pipeline import load_config, run_pipeline, write_outputs

    if not Path(args.log).exists():
        raise InputError(args.log, "no such file or folder")
    config = load_config(args.config)
    check_replaceable(args.out)  # fail now, not after minutes of matching
    result = run_pipeline(args.log, config, progress=not args.no_progress)
    out = write_outputs(result, args.out)
    r = result.report
    lc = r.loop_closures
    kfm = r.edges.keyframe_matches
    print(f"{r.scans} scans, {r.keyframes} keyframes; matches kept {kfm.kept}, dropped "
          f"{kfm.dropped}, inflated {kfm.inflated}, degenerate {kfm.degenerate}; loop closures "
          f"tried {lc.tried}, accepted {lc.accepted}, kept {lc.kept} (removed: {lc.removed_conflicting} "
          f"contradicting each other, {lc.removed_after_optimization} after the optimisation); "
          f"{r.timings_s['total']:.1f} s", file=sys.stdout)
    torn = r.torn_intervals
    if torn:
        worst = max(torn, key=lambda t: t.translation_m)
        print(f"warning: the optimum departs from both the scan match and the odometry at {len(torn)} keyframe "
              f"interval(s) (conflicting loop closures; largest {worst.translation_m:.2f} m at stamp "
              f"{worst.stamp:.3f}); report.json lists them under torn_intervals", file=sys.stderr)
    if r.backend.fallback:
        print(f"warning: {r.backend.fallback}", file=sys.stderr)
    print(f"outputs in {out}")
    return 0
