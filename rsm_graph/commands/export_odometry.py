"""`rsm-graph export-odometry`: the raw odometry pose at every scan stamp, as a TUM trajectory."""
from __future__ import annotations

from ._logargs import add_log_arguments, open_log, refuse_overwriting_inputs, skipped_note

HELP = "write the raw odometry pose at every scan stamp as a TUM trajectory (the baseline to compare against)"
DESCRIPTION = (HELP + ". Odometry is interpolated on SE(2) at each scan stamp (bags) or taken from the laser "
               "line (CARMEN). By default the pose of the robot base is written; --frame laser writes "
               "odometry ∘ base_T_laser, the pose of the scan itself.")


def add_arguments(parser) -> None:
    add_log_arguments(parser)
    parser.add_argument("out", metavar="OUT.tum", help="output TUM file (t x y z qx qy qz qw)")
    parser.add_argument("--frame", choices=("base", "laser"), default="base", help="which pose to write")


def main(args) -> int:
    import sys

    import numpy as np

    from ..errors import InputError
    from ..io.tum import write_tum
    from ..progress import Progress
    from ..se2 import compose, from_pose2

    refuse_overwriting_inputs(args.out, args.log)
    reader = open_log(args)
    stamps, poses = [], []
    bar = Progress(None, "export-odometry")
    missing = 0
    for scan in reader:
        bar.update()
        if scan.odom is None:
            missing += 1
            continue
        p = scan.odom_xyt()
        if args.frame == "laser":
            p = compose(p, from_pose2(scan.laser_offset))
        stamps.append(scan.stamp)
        poses.append(p)
    bar.close()
    if not poses:
        raise InputError(args.log, "the log has no odometry (no Odometry topic / ODOM lines / pose fields)")
    write_tum(args.out, np.array(stamps), np.array(poses))
    note = skipped_note(reader)
    extra = f"; {missing} scans without odometry left out" if missing else ""
    print(f"wrote {len(poses)} odometry poses ({args.frame} frame) to {args.out}{extra}")
    if note:
        print(note, file=sys.stderr)
    return 0
