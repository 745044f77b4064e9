"""`rsm-graph map`: occupancy grid (PGM + YAML for map_server) and a PNG from a log and any trajectory."""
from __future__ import annotations

import argparse

from ._logargs import add_log_arguments, check_numbers, open_log, skipped_note

HELP = "build an occupancy grid (map.pgm + map.yaml) and map.png from a log and a TUM trajectory"
DESCRIPTION = (HELP + ". Each scan is placed at the trajectory pose with the nearest stamp (within --tol); "
               "scans without one are left out. Returns that temporal persistence labels dynamic (moving people, "
               "carts) mark no cell occupied, their rays still clear the cells they cross, and a cell that later rays "
               "pass clearly through is free however long a body rested there (the change rule, "
               "dynamics.clear_views), unless --keep-dynamic. "
               "The output folder is replaced atomically.")


def add_arguments(parser) -> None:
    add_log_arguments(parser)
    parser.add_argument("trajectory", metavar="TRAJ.tum", nargs="?",
                        help="poses for the scans (TUM), e.g. from `run`; omitted: the laser poses the log's laser "
                             "lines hold (a corrected CARMEN log, e.g. from `export --to carmen`)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (replaced as a whole)")
    parser.add_argument("--resolution", type=float, default=0.05, metavar="M", help="cell size (m)")
    parser.add_argument("--frame", choices=("base", "laser"), default="base",
                        help="whether the trajectory holds robot (base) poses or laser poses")
    parser.add_argument("--tol", type=float, default=1e-3, metavar="S", help="stamp matching tolerance (s)")
    parser.add_argument("--scan-step", type=int, default=1, metavar="K", help="use every k-th matched scan")
    parser.add_argument("--beam-step", type=int, default=1, metavar="K", help="use every k-th beam")
    parser.add_argument("--max-range", type=float, metavar="M",
                        help="clip beams to this range (m) (default: no clipping)")
    parser.add_argument("--keep-dynamic", action="store_true",
                        help="map every return, also those temporal persistence labels dynamic (against the "
                             "neighbouring scans, at the trajectory's poses), in accumulated log-odds without the change "
                             "rule; by default they mark nothing occupied")
    parser.add_argument("--static", action="store_true", help=argparse.SUPPRESS)  # the default; kept for scripts
    parser.add_argument("--title", help="PNG title (default: the log's file name)")


def main(args) -> int:
    from pathlib import Path

    import numpy as np

    from ..atomic import check_replaceable
    from ..errors import RsmError
    from ..io.tum import read_tum
    from ..metrics import nearest_index

    check_numbers(resolution=args.resolution, tol_or_zero=args.tol, max_range=args.max_range)
    if args.scan_step < 1 or args.beam_step < 1:
        raise RsmError("--scan-step and --beam-step must be >= 1")
    inputs = (args.log, args.trajectory)
    check_replaceable(args.out, "map", inputs=inputs)  # before the (long) pass over the log
    if args.trajectory is None:
        return _map_log_poses(args)
    stamps, poses = read_tum(args.trajectory)
    reader = open_log(args)
    used_scans, used_poses, total, span = [], [], 0, [None, None]
    for scan in reader:
        total += 1
        span = [scan.stamp if span[0] is None else span[0], scan.stamp]
        i = int(nearest_index(stamps, [scan.stamp], args.tol)[0])
        if i >= 0:
            used_scans.append(scan)
            used_poses.append(poses[i])
    if not used_scans:
        raise RsmError(f"no scan of {args.log} has a pose in {args.trajectory} within {args.tol:g} s "
                       f"(log stamps {span[0]:.3f} to {span[1]:.3f}; trajectory stamps {float(stamps[0]):.3f} to "
                       f"{float(stamps[-1]):.3f})")
    _write(args, reader, used_scans, np.array(used_poses), args.frame, total, Path(args.trajectory).name, poses)
    return 0


def _map_log_poses(args) -> int:
    """The map from the laser poses stored in the log's own laser lines (a corrected log)."""
    import numpy as np

    from ..errors import InputError

    reader = open_log(args)
    scans = list(reader)
    missing = sum(s.log_pose is None for s in scans)
    if missing:
        raise InputError(args.log, f"{missing} of {len(scans)} scans carry no laser pose in the log (bags and "
                                   "RAWLASER lines have none); give a trajectory file")
    poses = np.array([s.log_pose for s in scans])
    _write(args, reader, scans, poses, "laser", len(scans), "log poses", poses)
    return 0


def _write(args, reader, used_scans, used_poses, frame, total, label, traj) -> None:
    """Build the grid of ``used_scans`` at ``used_poses`` and write map.pgm/.yaml/.png atomically."""
    import sys
    from pathlib import Path

    from ..atomic import atomic_directory
    from ..config import PipelineConfig
    from ..io.clearing import grid_options
    from ..io.mapfile import write_map
    from ..io.occupancy import build_grid, plan_grid
    from ..io.plot import plot_trajectory_png

    kw = dict(frame=frame, scan_step=args.scan_step, beam_step=args.beam_step)
    masks = None if args.keep_dynamic else _static_masks(used_scans, used_poses, frame)
    plan = plan_grid(used_poses, used_scans, resolution=args.resolution, max_range=args.max_range, **kw)
    clearing = {} if args.keep_dynamic else grid_options(PipelineConfig(), plan.resolution)
    grid = build_grid(used_poses, used_scans, resolution=plan.resolution, max_range=plan.max_range,
                      hit_masks=masks, **kw, **clearing)
    with atomic_directory(args.out, "map", inputs=(args.log, args.trajectory)) as tmp:
        write_map(grid, tmp / "map.pgm", tmp / "map.yaml")
        plot_trajectory_png(tmp / "map.png", grid=grid, trajectories={label: traj},
                            title=args.title or Path(args.log).name)
    h, w = grid.shape
    print(f"map {w}x{h} cells at {plan.resolution:g} m from {len(used_scans)} of {total} scans "
          f"-> {args.out}/map.pgm, map.yaml, map.png")
    note = skipped_note(reader)
    if note:
        print(note, file=sys.stderr)
    if plan.note:
        print(f"warning: {plan.note}", file=sys.stderr)


def _static_masks(scans, poses, frame: str) -> list:
    """Per scan, True for the beams temporal persistence labels static (the pipeline's default test)."""
    import numpy as np

    from .. import se2
    from ..config import PipelineConfig
    from ..tracking.dynamics import label_scans

    lasers = poses if frame == "laser" else np.array([se2.compose(q, s.laser_offset) for q, s in zip(poses, scans)])
    d = PipelineConfig()
    return [~m for m in label_scans(scans, lasers, d.matcher.persistence, d.dynamics.window, d.dynamics.stride)]
