"""`rsm-graph calibrate LOG`: estimate the log's beam spacing from the log alone (rsm_graph/calibration.py)."""
from __future__ import annotations

HELP = "estimate a log's beam spacing from its own scan matching (odometry-only drift against the loop-closed run)"
DESCRIPTION = (
    "Runs the pipeline once with loop closures (the reference), then with loop closures off at the "
    "configured beam spacing scaled over a grid (default ±2 % in 0.5 % steps), and reports the spacing "
    "whose odometry-only trajectory drifts least from the reference. A wrong spacing stretches every scan's bearings; scan matching cannot "
    "see that in its residuals, but the open-loop chain drifts several times more. Takes about a dozen "
    "pipeline runs; --workers runs them in parallel. With --out, writes the sensor section to put in the "
    "log's config.")


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG",
                        help="input log: CARMEN .clf/.log(.gz), ROS1 .bag, ROS2 bag folder or .mcap")
    parser.add_argument("--config", metavar="FILE", help="YAML config (keys as in configs/default.yaml); its "
                                                          "beam_spacing_deg, if set, is the starting point")
    parser.add_argument("--workers", type=int, default=1, help="pipeline runs in parallel (processes)")
    parser.add_argument("--range", type=float, default=2.0, metavar="PCT", dest="range_pct",
                        help="search the configured spacing ± this many percent")
    parser.add_argument("--step", type=float, default=0.5, metavar="PCT", dest="step_pct",
                        help="coarse grid step in percent (refined by ± half a step around the best)")
    parser.add_argument("--span", type=float, metavar="S",
                        help="drift window in seconds (default: 300 s, or a third of a shorter log)")
    parser.add_argument("--out", metavar="FILE.yaml", help="write 'sensor: {beam_spacing_deg: ...}' here (atomically)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar for the reference run")


def main(args) -> int:
    import sys
    from pathlib import Path

    from ..atomic import write_text
    from ..calibration import calibrate_beam_spacing, scale_grid
    from ..errors import InputError, RsmError
    from ..pipeline import load_config

    from ._logargs import refuse_overwriting_inputs

    if not Path(args.log).exists():
        raise InputError(args.log, "no such file or folder")
    if args.out:
        refuse_overwriting_inputs(args.out, args.log, args.config)  # now, not after the calibration runs
    if args.workers < 1:
        raise RsmError("--workers must be >= 1")
    if args.span is not None and args.span <= 0:
        raise RsmError("--span must be > 0 seconds")
    try:
        grid = scale_grid(args.range_pct, args.step_pct)
    except ValueError as exc:
        raise RsmError(f"--range/--step: {exc}") from None
    config = load_config(args.config)
    cal = calibrate_beam_spacing(args.log, config, workers=args.workers, span=args.span, coarse=grid,
                                 report=lambda line: print(line, file=sys.stderr, flush=True),
                                 progress=not args.no_progress)
    print(f"beam spacing: {cal.estimate_deg:.5f}° ({(cal.scale - 1) * 100:+.2f} % from {cal.configured_deg:.5f}°); "
          f"odometry-only drift over {cal.span_s:.0f} s at the configured spacing is {cal.drift_ratio:.2f}× the "
          f"lowest found")
    if cal.at_edge:
        print(f"warning: the lowest drift is at the edge of the ±{args.range_pct:g} % grid; the spacing may lie "
              "beyond it (try a larger --range)", file=sys.stderr)
    if len(cal.minima_deg) > 1:
        print(f"warning: the drift has {len(cal.minima_deg)} local minima "
              f"({', '.join(f'{x:.4f}°' for x in cal.minima_deg)}): "
              "single events in the log move it as much as the spacing does, so the estimate is uncertain "
              "by about that spread", file=sys.stderr)
    if args.out:
        write_text(args.out, f"# estimated by rsm-graph calibrate from {Path(args.log).name}\n"
                             f"sensor:\n  beam_spacing_deg: {cal.estimate_deg:.5f}\n")
        print(f"wrote {args.out}")
    return 0
