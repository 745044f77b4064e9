"""`rsm-graph info`: what a scan log holds (one streaming pass)."""
from __future__ import annotations

from ._logargs import add_log_arguments, open_log, refuse_overwriting_inputs, skipped_note

HELP = "summarise a scan log: scans, duration, beams, FOV, range limits, rates, topics, odometry"


def add_arguments(parser) -> None:
    add_log_arguments(parser)
    parser.add_argument("--json", metavar="OUT.json", help="also write the summary as JSON")


def summarise(reader) -> dict:
    """Stream the log once and collect the figures `info` prints."""
    import numpy as np

    stamps, beams, fovs, incs, rmins, rmaxs, valid_frac = [], set(), set(), set(), set(), set(), []
    with_odom = 0
    offset = None
    for scan in reader:
        stamps.append(scan.stamp)
        n = scan.n_beams
        beams.add(n)
        if n > 1:
            inc = float(scan.angles[1] - scan.angles[0])
            incs.add(round(np.degrees(inc), 6))
            fovs.add(round(np.degrees(scan.angles[-1] - scan.angles[0]), 4))
        rmins.add(round(scan.range_min, 4))
        rmaxs.add(round(scan.range_max, 4))
        valid_frac.append(float(scan.valid.mean()) if n else 0.0)
        with_odom += scan.odom is not None
        if offset is None:
            offset = [float(v) for v in scan.laser_offset]
    st = reader.stats
    t = np.asarray(stamps)
    dt = np.diff(t)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return {
        "log": str(reader.path), "format": st.format, "scan_source": st.scan_topic, "odometry_source": st.odom_topic,
        "scans": len(stamps), "first_stamp": float(t[0]), "last_stamp": float(t[-1]), "duration_s": duration,
        "scan_rate_hz": (len(t) - 1) / duration if duration > 0 else None,
        "median_scan_interval_s": float(np.median(dt)) if len(dt) else None,
        "beams": sorted(beams), "fov_deg_first_to_last_beam": sorted(fovs), "beam_spacing_deg": sorted(incs),
        "range_min_m": sorted(rmins), "range_max_m": sorted(rmaxs),
        "valid_beam_fraction_median": float(np.median(valid_frac)),
        "scans_with_odometry": with_odom, "odometry_messages": st.n_odom or None,
        "laser_offset_base_T_laser": offset, "laser_offset_source": st.laser_offset_source or None,
        "messages": dict(st.messages), "topic_types": st.topic_types or None, "skipped_malformed": st.skipped,
    }


def _fmt_list(v):
    return ", ".join(f"{x:g}" for x in v)


def main(args) -> int:
    import sys

    from ..atomic import write_json

    if args.json:
        refuse_overwriting_inputs(args.json, args.log)
    reader = open_log(args)
    s = summarise(reader)
    rate = f"{s['scan_rate_hz']:.2f} Hz" if s["scan_rate_hz"] else "n/a"
    lines = [
        f"log        {s['log']} ({s['format']})",
        f"scans      {s['scans']} from {s['scan_source']}, {s['first_stamp']:.6f} .. {s['last_stamp']:.6f} "
        f"({s['duration_s']:.1f} s, {rate}, median interval {s['median_scan_interval_s'] or 0:.4f} s)",
        f"beams      {_fmt_list(s['beams'])}; spacing {_fmt_list(s['beam_spacing_deg'])} deg; first-to-last "
        f"{_fmt_list(s['fov_deg_first_to_last_beam'])} deg",
        f"ranges     min {_fmt_list(s['range_min_m'])} m, max {_fmt_list(s['range_max_m'])} m (readings >= max = no "
        f"return); median valid fraction {s['valid_beam_fraction_median']:.3f}",
        f"odometry   {s['scans_with_odometry']}/{s['scans']} scans"
        + (f" from {s['odometry_source']}" if s["odometry_source"] else "")
        + (f" ({s['odometry_messages']} messages)" if s["odometry_messages"] else ""),
        f"laser      base_T_laser = ({', '.join(f'{v:.4f}' for v in s['laser_offset_base_T_laser'])})"
        + (f" from {s['laser_offset_source']}" if s["laser_offset_source"] else ""),
    ]
    if s["topic_types"]:
        lines.append("topics     " + "; ".join(f"{t} {s['topic_types'][t]} ({n})" for t, n in sorted(s["messages"].items())))
    else:
        lines.append("messages   " + ", ".join(f"{k} {v}" for k, v in sorted(s["messages"].items())))
    print("\n".join(lines))
    note = skipped_note(reader)
    if note:
        print(note, file=sys.stderr)
    if args.json:
        write_json(args.json, s)
    return 0
