"""`rsm-graph demo`: the pipeline on the embedded simulated warehouse log, scored against its ground truth."""
from __future__ import annotations

from pathlib import Path

HELP = "run the pipeline on the embedded simulated warehouse log and compare robust vs plain L2"
DESCRIPTION = (
    "Run the default pipeline on data/demo.clf.gz (a simulated warehouse with people, vehicles, doors "
    "and a crowd), write its outputs, and print a summary: scans, loop closures, dropped/inflated edges, "
    "ATE and relation error against the ground truth for the robust default and for the same pipeline "
    "with L2 and no edge policy, and how well the front end's dynamic-point flags find the simulator's "
    "mover returns. trajectory.png shows the map, the ground truth and both estimates.")

# The demo log and the default config ship inside the package (rsm_graph/data, rsm_graph/configs: links to
# the checkout's data/ and configs/, copied into a wheel), so an installed rsm-graph finds them anywhere.
PACKAGE = Path(__file__).resolve().parents[1]
DATA = PACKAGE / "data"
DEFAULT_CONFIG = PACKAGE / "configs" / "default.yaml"
#: the command that made data/ (tests regenerate it and compare bytes)
REGENERATE = "rsm-graph simulate warehouse --seed 1 --out data --name demo"


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="out/demo", metavar="DIR", help="output folder (replaced atomically)")
    parser.add_argument("--log", default=str(DATA / "demo.clf.gz"), metavar="LOG",
                        help="simulated log; NAME.gt.tum, NAME.relations and NAME.movers.txt.gz must sit beside it")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG) if DEFAULT_CONFIG.exists() else None,
                        metavar="FILE", help="pipeline config for the robust run")
    parser.add_argument("--no-baseline", action="store_true", help="skip the L2 / no-edge-policy comparison run")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _companions(log: Path) -> dict[str, Path]:
    from ..errors import InputError
    from ..sim.simulate import output_paths

    name = log.name
    for suffix in (".clf.gz", ".clf", ".log.gz", ".log"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    paths = output_paths(log.parent, name)
    for what in ("gt", "relations", "labels"):
        if not paths[what].exists():
            raise InputError(paths[what], f"missing beside the demo log (regenerate with: {REGENERATE})")
    return paths


def _summary_lines(report, scores: dict, detection, persistence_only, out: Path) -> list[str]:
    lc = report.loop_closures
    kfm = report.edges.keyframe_matches
    nkf = report.edges.nonkeyframe_matches
    lines = [
        f"scans {report.scans} ({report.duration_s:.0f} s of log), keyframes {report.keyframes}, "
        f"pipeline {report.timings_s['total']:.1f} s",
        f"loop closures: tried {lc.tried}, accepted {lc.accepted}, kept {lc.kept}",
        f"keyframe matches: kept {kfm.kept}, dropped {kfm.dropped}, inflated {kfm.inflated}, "
        f"degenerate {kfm.degenerate} (other scans: dropped {nkf.dropped}, inflated {nkf.inflated})",
        "",
        f"{'against ground truth':34s} {'ATE rmse':>9s} {'ATE max':>8s} {'relations (mean)':>22s}",
    ]
    for label, s in scores.items():
        lines.append(f"{label:34s} {s['ate_rmse_m']:8.3f}m {s['ate_max_m']:7.3f}m "
                     f"{s['rel_trans_m']:9.4f} m {s['rel_rot_deg']:7.3f}°")
    if "L2, no edge policy" in scores:
        robust, plain = scores["robust default"]["ate_rmse_m"], scores["L2, no edge policy"]["ate_rmse_m"]
        lines.append(f"ATE of L2 / ATE of robust: {plain / robust:.1f}x")
    lines += ["", f"dynamic points (front end vs simulator labels, {detection.scans} scans, "
                  f"{detection.mover_points} of {detection.points} returns on movers): "
                  f"precision {detection.precision:.2f}, recall {detection.recall:.2f} "
                  f"(persistence filter alone: precision {persistence_only.precision:.2f}, "
                  f"recall {persistence_only.recall:.2f})"]
    lines += ["", f"outputs in {out}/ (trajectory.tum, keyframes.tum, graph.g2o, map.pgm/.yaml, trajectory.png, "
                  f"report.json, report.html, demo.json)"]
    return lines


def _finite(d: dict) -> dict:
    """NaN (e.g. the precision of no flags at all) as null, so that demo.json stays valid JSON."""
    return {k: (None if isinstance(v, float) and v != v else v) for k, v in d.items()}


def main(args) -> int:
    import sys

    import numpy as np

    from .. import se2
    from ..atomic import check_replaceable
    from ..errors import InputError
    from ..io.relations import read_relations
    from ..io.scans import read_scans
    from ..io.tum import read_tum
    from ..pipeline import load_config
    from ..sim.evaluate import score_trajectory
    from ..sim.simulate import read_labels

    log = Path(args.log)
    if not log.exists():
        raise InputError(log, f"demo log not found (regenerate it with: {REGENERATE})")
    paths = _companions(log)
    config = load_config(args.config)
    inputs = (log, args.config, *paths.values())
    check_replaceable(args.out, "demo", inputs=inputs)  # a bad --out fails now, not after the two runs
    gt_stamps, gt = read_tum(paths["gt"])
    relations = read_relations(paths["relations"])
    label_stamps, labels = read_labels(paths["labels"])
    scans = list(read_scans(log))
    stamps = np.array([s.stamp for s in scans])
    if len(label_stamps) != len(scans) or np.abs(label_stamps - stamps).max() > 1e-3:
        raise InputError(paths["labels"], "the mover labels do not belong to this log's scans")
    result, base, detection, persistence_only = _run_both(args, log, config, scans, labels)

    scores = {}
    if all(s.odom is not None for s in scans):
        odometry = np.array([se2.compose(s.odom_xyt(), se2.from_pose2(s.laser_offset)) for s in scans])
        scores["odometry only"] = score_trajectory(stamps, odometry, gt_stamps, gt, relations)
    scores["robust default"] = score_trajectory(result.stamps, result.poses, gt_stamps, gt, relations)
    trajectories = {}
    if base is not None:
        scores["L2, no edge policy"] = score_trajectory(base[0], base[1], gt_stamps, gt, relations)
        trajectories["L2, no edge policy"] = base[1]
    # the robust estimate is drawn last: where it agrees with the ground truth it must still be visible
    trajectories = {"ground truth": gt, **trajectories, "robust default": result.poses}
    out = Path(args.out)
    summary = {"log": str(log), "scores": scores,
               "dynamic_points": _finite({**detection.__dict__, "f1": detection.f1()}),
               "dynamic_points_persistence_filter": _finite({**persistence_only.__dict__,
                                                             "f1": persistence_only.f1()}),
               "baseline_overrides": None}
    notes = _write_demo(out, inputs, result, base, trajectories, summary, log)
    print("\n".join(_summary_lines(result.report, scores, detection, persistence_only, out)))
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    return 0


def _run_both(args, log, config, scans, labels):
    """The robust default run here and, unless --no-baseline, the plain baseline in a second process at the
    same time (2 cores: half the time); then the dynamic-point scores of the robust run."""
    import sys

    from ..pipeline import run_pipeline
    from ..sim.evaluate import BASELINE_OVERRIDES, dynamic_detection, run_trajectory
    from ..workers import spawn_pool

    pool = baseline = base = None
    if not args.no_baseline:
        pool = spawn_pool(1)
        baseline = pool.apply_async(run_trajectory, (str(log), args.config, BASELINE_OVERRIDES))
    if not args.no_progress:
        print(f"robust default pipeline on {log}" + ("" if args.no_baseline else
              " (the L2 / no-edge-policy run goes on in a second process)"), file=sys.stderr)
    try:
        result = run_pipeline(str(log), config, progress=not args.no_progress)
        if not args.no_progress:
            print("scoring the front end's dynamic points against the simulator's labels ...", file=sys.stderr)
        detection, persistence_only = dynamic_detection(scans, result.poses, labels, config.matcher)
        if baseline is not None:
            base = baseline.get()
    finally:
        if pool is not None:
            pool.terminate()  # an error or Ctrl-C in this process must not wait for the baseline run
            pool.join()
    return result, base, detection, persistence_only


def _write_demo(out, inputs, result, base, trajectories, summary, log) -> list:
    """The demo's output folder: the run's files, the baseline's trajectory, a trajectory.png with the
    ground truth and both estimates (replacing the run's), demo.json; returns the run's warnings."""
    from dataclasses import replace

    from ..atomic import atomic_directory, write_json
    from ..io.plot import plot_trajectory_png
    from ..io.tum import write_tum
    from ..outputs import position_ellipses, run_grid
    from ..pipeline import write_outputs
    from ..sim.evaluate import BASELINE_OVERRIDES

    config = result.config
    no_png = replace(result, config=replace(config, output=replace(config.output, png=False)))
    notes: list[str] = []
    with atomic_directory(out, "demo", inputs=inputs) as tmp:
        write_outputs(no_png, tmp, notes=notes)
        if base is not None:
            write_tum(tmp / "trajectory_l2.tum", base[0], base[1])
        grid, _note = run_grid(result)
        kf = result.keyframe_poses
        plot_trajectory_png(tmp / "trajectory.png", grid=grid, trajectories=trajectories,
                            loop_closures=[(kf[j, :2], kf[i, :2]) for j, i in result.loop_closures],
                            title=f"rsm-graph demo: {log.name}, ground truth and estimates",
                            ellipses=position_ellipses(result))
        write_json(tmp / "demo.json", dict(summary, baseline_overrides=BASELINE_OVERRIDES if base is not None
                                           else None))
    return notes
