"""`rsm-graph simulate WORLD`: a simulated LiDAR log with ground truth, relations and mover labels."""
from __future__ import annotations

HELP = "simulate a robot with a 2D LiDAR in a world (CARMEN log + ground truth + relations + mover labels)"
DESCRIPTION = (
    "Drive the world's route with a ray-cast 2D LiDAR and drifting wheel odometry among moving people, "
    "vehicles, doors and crowds, and write NAME.clf.gz (CARMEN), NAME.gt.tum (laser ground truth), "
    "NAME.gt_base.tum, NAME.relations (Freiburg format, for 'rsm-graph eval') and NAME.movers.txt.gz "
    "(per scan, the beams that hit a moving body), and with --bag a ROS 2 bag. The same seed and config "
    "write the same bytes. WORLD is a built-in name (office, warehouse, corridor) or a YAML/JSON world file.")


def add_arguments(parser) -> None:
    parser.add_argument("world", metavar="WORLD", help="built-in world name or world file (.yaml/.json)")
    parser.add_argument("--out", default=".", metavar="DIR", help="output folder")
    parser.add_argument("--name",
                        help="output file stem, a plain name (default: the world's name)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (noise, odometry, crowd layout)")
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="YAML with simulation settings (keys of SimConfig: lidar, motion, odometry, ...)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="stop after S seconds (default: the whole route)")
    parser.add_argument("--no-movers", action="store_true", help="a static world (no people, vehicles, doors)")
    parser.add_argument("--bag", choices=("sqlite3", "mcap"), default=None,
                        help="also write the log as a ROS 2 bag folder NAME_ros2/ (/scan, /odom, /tf_static) "
                             "with this storage")


def main(args) -> int:
    from dataclasses import replace
    from pathlib import Path

    from ..config import from_dict, load_yaml
    from ..errors import ConfigError, RsmError
    from ..sim.simulate import SimConfig, simulate
    from ..sim.world import load_world

    config = SimConfig()
    if args.config:
        try:
            config = from_dict(SimConfig, load_yaml(args.config))
        except ConfigError as exc:
            if str(exc).startswith(f"{args.config}:"):  # load_yaml already named the file
                raise
            raise ConfigError(f"{args.config}: {exc}") from None
    if args.duration is not None:
        if not args.duration > 0:
            raise RsmError(f"--duration must be > 0, got {args.duration}")
        config = replace(config, duration=args.duration)
    if args.no_movers:
        config = replace(config, movers=False)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise RsmError(f"--out {args.out}: exists and is not a folder")
    if not out.exists():
        from ..atomic import check_output_location

        check_output_location(out)  # now, not after the simulation
    world = load_world(args.world)
    name = args.name or world.name
    if Path(name).name != name or name in (".", ".."):
        raise RsmError(f"--name {name!r}: must be a plain file stem (no folders); use --out for the folder")
    log, paths = simulate(world, config, seed=args.seed, out_dir=args.out, name=name)
    if args.bag:
        from ..sim.bag import write_ros2_bag

        paths["ros2 bag"] = out / f"{name}_ros2"  # as given, like the other paths (the writer returns it absolute)
        write_ros2_bag(log, paths["ros2 bag"], args.bag)
    on = log.on_mover.sum(axis=1)
    returns = (log.ranges < config.lidar.range_max).sum(axis=1)
    share = on / (returns + (returns == 0))
    print(f"simulated {len(log.stamps)} scans ({log.stamps[-1] - log.stamps[0]:.1f} s at {config.lidar.rate_hz:g} Hz, "
          f"{config.lidar.beams} beams over {config.lidar.fov_deg:g}°) in world {world.name!r}, seed {args.seed}")
    print(f"returns from moving bodies: {100 * share.mean():.1f} % on average, {100 * share.max():.1f} % at most; "
          f"{len(log.slips)} wheel-slip events; {len(log.relations)} relations")
    for what, path in paths.items():
        print(f"  {what:10s} {path}")
    return 0
