"""`rsm-graph run LOG`: the whole pipeline on one log, outputs written atomically to a folder."""
from __future__ import annotations

from ._logargs import add_log_arguments, check_numbers, skipped_note

HELP = "run the SLAM pipeline on a log (CARMEN / ROS bag): trajectory, graph, map and report"
DESCRIPTION = (
    "Match every scan against a local submap (odometry as the guess), build a GTSAM pose graph of the "
    "keyframes with robust scan-match, odometry and loop-closure edges, optimise it, and write "
    "trajectory.tum (every scan), keyframes.tum, graph.g2o, labels.npz (per-beam dynamic labels), "
    "map.pgm/map.yaml (static returns), trajectory.png and "
    "report.json to the output folder. The folder appears complete or not at all. Several logs: those that "
    "continue each other (a recording split in files) are one trajectory; separate sessions are linked by a "
    "global place search into one graph and map, each in its own session_K folder (docs/sessions.md).")


def add_arguments(parser) -> None:
    add_log_arguments(parser, "input log(s): CARMEN .clf/.log(.gz), ROS1 .bag, ROS2 bag folder or .mcap",
                      many=True)
    parser.add_argument("--config", metavar="FILE", default=None, help="YAML config (keys as in configs/default.yaml); "
                                                       "omitted keys keep their defaults; the log options above "
                                                       "override its sensor section")
    parser.add_argument("--out", metavar="DIR", default="rsm_out", help="output folder (replaced atomically)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="processes for the work that runs side by side (default: the config's workers, "
                             "else the machine's cores); the outputs are the same for every N")


def sensor_from_args(config, args):
    """The config with the log options of the command line put into its sensor section."""
    from dataclasses import replace

    s = config.sensor
    changes = {k: getattr(args, k) for k in ("scan_topic", "odom_topic", "beam_spacing_deg", "range_max")
               if getattr(args, k) is not None}
    if args.no_check_stamps:
        changes["check_stamps"] = False
    return replace(config, sensor=replace(s, **changes)) if changes else config


def main(args) -> int:
    import dataclasses
    import os
    import sys

    from ..atomic import check_replaceable
    from ..io.scans import count_scans, read_scans
    from ..pipeline import load_config, run_scans, write_outputs
    from ..progress import Progress

    # everything that can be wrong with the command is found before the first scan is matched
    check_numbers(beam_spacing_deg=args.beam_spacing_deg, range_max=args.range_max)
    config = sensor_from_args(load_config(args.config), args)
    if args.workers is not None:
        if args.workers < 1:
            from ..errors import RsmError

            raise RsmError(f"--workers must be >= 1, got {args.workers}")
        config = dataclasses.replace(config, workers=args.workers)
    logs = list(args.log) if isinstance(args.log, (list, tuple)) else [args.log]
    check_replaceable(args.out, "run", inputs=(*logs, args.config))
    if len(logs) > 1:
        return _main_many(args, logs, config)
    args.log = logs[0]
    s = config.sensor
    reader = read_scans(args.log, scan_topic=s.scan_topic, odom_topic=s.odom_topic, skip_bad=args.skip_bad,
                        beam_spacing_deg=s.beam_spacing_deg, range_max=s.range_max, check_stamps=s.check_stamps)
    bar = None
    if not args.no_progress:
        bar = Progress(count_scans(args.log, s.scan_topic) or None, label="rsm-graph run", unit="scans")
    # the absolute path: `rsm-graph export` finds the log from report.json, from any working folder
    result = run_scans(reader, config, bar, source=os.path.abspath(args.log))
    st = reader.stats
    result = dataclasses.replace(result, report=dataclasses.replace(
        result.report, skipped_malformed=st.skipped, skipped_examples=tuple(st.skipped_examples),
        logs=(os.path.abspath(args.log),)))
    notes: list[str] = []
    out = write_outputs(result, args.out, notes=notes, inputs=(args.log, args.config))
    _summary(result)
    note = skipped_note(reader)
    if note:
        print(note, file=sys.stderr)
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    print(f"outputs in {out}")
    return 0


def _main_many(args, logs, config) -> int:
    """Several logs: continuing ones as one trajectory, separate sessions linked (rsm_graph.sessions)."""
    import sys

    from ..pipeline import write_outputs
    from ..sessions import run_many, write_many

    many = run_many(logs, config, skip_bad=args.skip_bad, progress=not args.no_progress)
    for c in many.continuations:
        verdict = "continues" if c.continues else "does not continue"
        print(f"{c.later} {verdict} {c.earlier}: {c.reason}")
    notes: list[str] = []
    if len(many.sessions) == 1:
        result = many.sessions[0].result
        out = write_outputs(result, args.out, notes=notes, inputs=(*logs, args.config))
        _summary(result)
    else:
        out = write_many(many, args.out, notes=notes, inputs=(*logs, args.config))
        for s in many.sessions:
            r = s.result.report
            where = ("the common frame" if s.linked_to is None else f"linked to session {s.linked_to}: "
                     f"{s.link.reason}") if s.linked else f"NOT linked ({s.link.reason if s.link else 'no search'})"
            print(f"session {s.index}: {len(s.logs)} log(s), {r.scans} scans, {r.keyframes} keyframes; {where}")
        unlinked = [s.index for s in many.sessions if not s.linked]
        if unlinked:
            print(f"warning: session(s) {', '.join(map(str, unlinked))} could not be linked to the others; they "
                  f"keep their own frame (session_K folders) and are left out of the joint map", file=sys.stderr)
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    print(f"outputs in {out}")
    return 0


def _summary(result) -> None:
    import sys

    r = result.report
    lc = r.loop_closures
    kfm = r.edges.keyframe_matches
    print(f"{r.scans} scans, {r.keyframes} keyframes; matches kept {kfm.kept}, dropped "
          f"{kfm.dropped}, inflated {kfm.inflated}, degenerate {kfm.degenerate}; loop closures "
          f"tried {lc.tried}, accepted {lc.accepted}, kept {lc.kept} (removed: {lc.removed_conflicting} "
          f"contradicting each other, {lc.removed_after_optimization} after the optimisation); "
          f"{len(r.unsupported_jumps)} unsupported jump(s); {r.timings_s['total']:.1f} s", file=sys.stdout)
    torn = r.torn_intervals
    if torn:
        worst = max(torn, key=lambda t: t.translation_m)
        print(f"warning: the optimum departs from both the scan match and the odometry at {len(torn)} keyframe "
              f"interval(s) (conflicting loop closures; largest {worst.translation_m:.2f} m at stamp "
              f"{worst.stamp:.3f}); report.json lists them under torn_intervals", file=sys.stderr)
    if r.unsupported_jumps:
        worst = max(r.unsupported_jumps, key=lambda t: t.translation_m + t.rotation_deg / 10)
        print(f"warning: {len(r.unsupported_jumps)} jump(s) of the trajectory that neither the odometry nor a scan "
              f"match supports (largest {worst.translation_m:.2f} m / {worst.rotation_deg:.1f}° at stamp "
              f"{worst.stamp:.3f}); report.json lists them under unsupported_jumps", file=sys.stderr)
    if r.backend.fallback:
        print(f"warning: {r.backend.fallback}", file=sys.stderr)
