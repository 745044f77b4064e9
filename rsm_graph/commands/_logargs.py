"""Options shared by the commands that read a scan log (info, export-odometry, map, run)."""
from __future__ import annotations


def add_log_arguments(parser, log_help: str = "scan log: CARMEN .clf/.log[.gz], ROS1 .bag, ROS2 bag folder or .mcap") -> None:
    parser.add_argument("log", metavar="LOG", help=log_help)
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
    """Stop before any work when an output path names one of the inputs (it would be replaced)."""
    import os

    from ..errors import RsmError

    for path in inputs:
        if path is not None and os.path.exists(out) and os.path.exists(path) and os.path.samefile(out, path):
            raise RsmError(f"{out}: is an input of this command; choose another output path")
