"""`rsm-graph export RUN_DIR --to FORMAT OUT`: a run's poses for mapping tools (core: rsm_graph/export.py)."""
from __future__ import annotations

HELP = "export a run's poses with the log's scans: corrected CARMEN log, ROS 2 bag / MCAP, KITTI, CSV, TUM"
DESCRIPTION = (
    "Read the log a run folder names again and write it with the run's estimated poses. carmen: a corrected "
    "CARMEN log (ROBOTLASER1 lines whose poses are the estimate; keyframe scans by default, as the classic "
    "corrected logs; `rsm-graph map LOG` reads its poses); ros2 / mcap: a ROS 2 bag folder with /scan, "
    "/tf map->base_link at every scan, /tf_static, /odom and a nav_msgs/Path on /path; kitti: a folder with "
    "poses.txt and times.txt; csv, tum: one file. Outputs appear complete or not at all.")


def add_arguments(parser) -> None:
    parser.add_argument("run_dir", metavar="RUN_DIR", help="output folder of `rsm-graph run`")
    parser.add_argument("out", metavar="OUT", help="output file (carmen, csv, tum) or folder (ros2, mcap, kitti)")
    parser.add_argument("--to", required=True, metavar="FORMAT",
                        help="carmen, ros2, mcap, kitti, csv or tum")
    parser.add_argument("--log", action="append", metavar="PATH",
                        help="the run's log, when it is no longer where report.json says (repeat for a run of "
                             "several logs, in their order)")
    parser.add_argument("--scans", choices=("all", "keyframes"),
                        help="which scans to write (default: keyframes for carmen, all for the others)")
    parser.add_argument("--frame", choices=("laser", "base"), default="laser",
                        help="kitti/csv/tum: laser poses (as trajectory.tum) or robot base poses")


def main(args) -> int:
    from ..export import check_export_output, check_format, describe, export_run

    fmt = check_format(args.to)
    check_export_output(args.out, fmt, args.run_dir, args.log or ())
    summary = export_run(args.run_dir, fmt, args.out, logs=args.log, scans=args.scans, frame=args.frame)
    print(describe(summary))
    return 0
