"""Options shared by the commands that read a scan log (info, export-odometry, map, run)."""
from __future__ import annotations



def check_numbers(**options) -> None:
    """Raise RsmError for the first option whose value is given but not a finite number > 0 (``nan`` and
    ``inf`` parse as floats; refused here, before any work). Keys are option names with ``_`` for ``-``;
    a key ending in ``_or_zero`` allows 0."""
    import math

    from ..errors import RsmError

    for name, value in options.items():
        zero = name.endswith("_or_zero")
        flag = "--" + name.removesuffix("_or_zero").replace("_", "-")
        if value is None:
            continue
        if not math.isfinite(value) or not (value >= 0 if zero else value > 0):
            raise RsmError(f"{flag} must be a finite number {'>= 0' if zero else '> 0'}, got {value!r}")


def add_log_arguments(parser, log_help: str = "scan log: CARMEN .clf/.log[.gz], ROS1 .bag, ROS2 bag folder or .mcap",
                      many: bool = False) -> None:
    parser.add_argument("log", metavar="LOG", help=log_help, nargs="+" if many else None)
    parser.add_argument("--scan-topic", metavar="TOPIC",
                        help="LaserScan topic of a bag, or CARMEN laser message (FLASER, ROBOTLASER1, RAWLASER1, "
                             "...); found automatically when unambiguous")
    parser.add_argument("--odom-topic", metavar="TOPIC", help="Odometry topic of a bag (automatic when unambiguous)")
    parser.add_argument("--skip-bad", action="store_true",
                        help="skip malformed lines/messages (and scans with bad stamps) and report how many, "
                             "instead of stopping at the first")
    parser.add_argument("--no-check-stamps", action="store_true",
                        help="accept duplicate or decreasing scan stamps (logs without a usable clock)")
    parser.add_argument("--beam-spacing-deg", type=float, metavar="DEG",
                        help="override the stored beam spacing (angles = angle_min + i*DEG)")
    parser.add_argument("--range-max", type=float, metavar="M",
                        help="override the stored maximum range (readings >= M are 'no return')")


def open_log(args):
    from ..io.scans import read_scans

    check_numbers(beam_spacing_deg=args.beam_spacing_deg, range_max=args.range_max)
    return read_scans(args.log, scan_topic=args.scan_topic, odom_topic=args.odom_topic, skip_bad=args.skip_bad,
                      beam_spacing_deg=args.beam_spacing_deg, range_max=args.range_max,
                      check_stamps=not args.no_check_stamps)


def skipped_note(reader) -> str:
    st = reader.stats
    if not st.skipped:
        return ""
    first = st.skipped_examples[0] if st.skipped_examples else ""
    return f"skipped {st.skipped} malformed record(s) (first: {first})"


def refuse_overwriting_inputs(out, *inputs) -> None:
    """Stop before any work when an output file cannot be written: it names one of the inputs (it would
    be replaced), or its folder cannot be created."""
    import os

    from ..atomic import check_output_location
    from ..errors import RsmError

    for path in inputs:
        if path is not None and os.path.exists(out) and os.path.exists(path) and os.path.samefile(out, path):
            raise RsmError(f"{out}: is an input of this command; choose another output path")
    if os.path.isdir(out):
        raise RsmError(f"{out}: is a folder; give a file name")
    check_output_location(out)


def refuse_clashing_outputs(**outputs) -> None:
    """Stop before any work when two output options name the same file (one would overwrite the other)."""
    import os

    from ..errors import RsmError

    seen = {}
    for option, path in outputs.items():
        if path is None:
            continue
        key = os.path.realpath(path)
        if key in seen:
            raise RsmError(f"{path}: given to both --{seen[key]} and --{option}; choose two different files")
        seen[key] = option.replace("_", "-")
