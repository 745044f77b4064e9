"""Simulate a robot with a 2D LiDAR driving through a world, and write what a real robot would log.

:func:`generate` is pure (world + config + seed → :class:`SimLog` in memory); :func:`write_log` writes it;
:func:`simulate` does both. Written files, for ``name``:

* ``<name>.clf.gz`` — CARMEN log (ROBOTLASER1 with the FOV and max range, odometry pose per scan);
* ``<name>.gt.tum`` — ground-truth *laser* poses at the scan stamps (the frame of the relations);
* ``<name>.gt_base.tum`` — ground-truth robot base poses;
* ``<name>.relations`` — Freiburg relations ``t1 t2 x y z roll pitch yaw`` (laser poses), so
  ``rsm-graph eval`` works on the log: consecutive pairs along the path plus revisits (loop pairs);
* ``<name>.movers.txt.gz`` — per scan, the indices of the beams whose return came from a moving body.

Everything derives from one seed through independent streams (crowd layout, odometry, lidar noise,
relation sampling), so the same seed writes the same bytes; gzip headers carry no time stamp.
"""
from __future__ import annotations

import gzip
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UsageError
from .. import se2
from ..atomic import write_bytes
from .lidar import LidarConfig, laser_pose, measure
from .motion import MotionConfig, OdometryConfig, follow_waypoints, sample, slip_intervals, wheel_odometry
from .movers import build_movers, mover_shapes
from .world import World


@dataclass(frozen=True)
class RelationsConfig:
    step: int = field(default=5, metadata=dict(min=1, help="a local relation starts at every step-th scan"))
    min_motion: float = field(default=0.5, metadata=dict(
        min=0.0, help="a local relation spans the first later scan at least this far away (m) or 15° turned"))
    loops: int = field(default=200, metadata=dict(min=0, help="number of revisit (loop) relations"))
    loop_radius: float = field(default=1.5, metadata=dict(min=0.0, help="revisit pairs lie within this distance (m)"))
    loop_min_travel: float = field(default=15.0, metadata=dict(
        min=0.0, help="revisit pairs are at least this far apart along the path (m)"))


@dataclass(frozen=True)
class SimConfig:
    duration: float | None = field(default=None, metadata=dict(
        min=0.1, help="stop after this many seconds (null: drive the whole route)"))
    start_stamp: float = field(default=1000.0, metadata=dict(min=0.0, help="stamp of the first scan (s)"))
    movers: bool = field(default=True, metadata=dict(help="simulate the world's moving bodies"))
    lidar: LidarConfig = field(default_factory=LidarConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    relations: RelationsConfig = field(default_factory=RelationsConfig)


@dataclass(frozen=True, eq=False)
class SimLog:
    """A simulated log in memory (all arrays indexed by scan)."""

    world: str
    stamps: np.ndarray        # (N,)
    truth: np.ndarray         # (N, 3) world_T_base
    odom: np.ndarray          # (N, 3) odometry pose of the base
    ranges: np.ndarray        # (N, B) as reported (no return = range_max)
    on_mover: np.ndarray      # (N, B) bool: the return came from a moving body
    relations: np.ndarray     # (K, 5): t1, t2, x, y, θ (laser poses)
    slips: tuple              # (start, end, gain, yaw rate) per slip event, relative seconds
    lidar: LidarConfig

    def laser_truth(self) -> np.ndarray:
        return laser_pose(self.truth, self.lidar)

    @property
    def angles(self) -> np.ndarray:
        return self.lidar.angles()


def _streams(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def generate(world: World, config: SimConfig = SimConfig(), seed: int = 0, route=None) -> SimLog:
    """Drive ``route`` (default: the world's) and record scans, odometry and labels (no files)."""
    crowd_rng, odom_rng, lidar_rng, rel_rng = _streams(seed, 4)
    route = world.route if route is None else np.asarray(route, dtype=float)
    if len(route) < 2:
        raise UsageError(f"world {world.name!r} has no route (need at least 2 waypoints)")
    lid = config.lidar
    steps = follow_waypoints(route, config.motion, max_time=config.duration)
    dt = config.motion.dt
    total = (len(steps) - 1) * dt
    duration = total if config.duration is None else min(config.duration, total)
    rel_t = np.arange(0.0, duration + 1e-9, 1.0 / lid.rate_hz)
    slips = slip_intervals(total, config.odometry, odom_rng)
    odom_steps = wheel_odometry(steps, dt, config.odometry, odom_rng, slips)
    # µm / µrad rounding keeps the written log identical across platforms whose libm differ in the last ulp
    truth = np.round(sample(steps, dt, rel_t), 6)
    odom = np.round(sample(odom_steps, dt, rel_t), 6)
    movers = build_movers(world.movers, crowd_rng, world.source or world.name) if config.movers else ()

    n_static_seg, n_static_cir = len(world.segments), len(world.circles)
    ranges = np.empty((len(rel_t), lid.beams))
    on_mover = np.zeros((len(rel_t), lid.beams), bool)
    lasers = laser_pose(truth, lid)
    for k, t in enumerate(rel_t):
        mseg, mcir, seg_moving, cir_moving = mover_shapes(movers, float(t), robot_xy=truth[k, :2])
        segs = np.vstack([world.segments, mseg])
        cirs = np.vstack([world.circles, mcir])
        moving_seg = np.concatenate([np.zeros(n_static_seg, bool), seg_moving])
        moving_cir = np.concatenate([np.zeros(n_static_cir, bool), cir_moving])
        ranges[k], on_mover[k] = measure(lid, lasers[k], segs, cirs, moving_seg, moving_cir, lidar_rng)
    stamps = np.round(config.start_stamp + rel_t, 6)
    relations = make_relations(stamps, lasers, truth, config.relations, rel_rng)
    return SimLog(world=world.name, stamps=stamps, truth=truth, odom=odom, ranges=ranges, on_mover=on_mover,
                  relations=relations, slips=tuple(slips), lidar=lid)


def make_relations(stamps, lasers, truth, cfg: RelationsConfig, rng: np.random.Generator) -> np.ndarray:
    """Freiburg-style relations between laser poses: local pairs along the path and revisit pairs."""
    n = len(stamps)
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(truth[:, :2], axis=0).T))])
    pairs = []
    for i in range(0, n, cfg.step):
        d = np.hypot(*(truth[i + 1:, :2] - truth[i, :2]).T)
        turned = np.abs(se2.wrap_angle(truth[i + 1:, 2] - truth[i, 2]))
        far = np.nonzero((d >= cfg.min_motion) | (turned >= np.deg2rad(15.0)))[0]
        if len(far):
            pairs.append((i, i + 1 + int(far[0])))
    if cfg.loops and n > 1:
        from scipy.spatial import cKDTree

        cand = np.array(sorted(cKDTree(lasers[:, :2]).query_pairs(cfg.loop_radius)), dtype=int).reshape(-1, 2)
        keep = np.abs(travelled[cand[:, 1]] - travelled[cand[:, 0]]) >= cfg.loop_min_travel
        keep &= np.abs(se2.wrap_angle(lasers[cand[:, 1], 2] - lasers[cand[:, 0], 2])) < np.deg2rad(60.0)
        cand = cand[keep]
        if len(cand):
            pick = np.sort(rng.choice(len(cand), size=min(cfg.loops, len(cand)), replace=False))
            pairs += [tuple(p) for p in cand[pick]]
    if not pairs:
        return np.zeros((0, 5))
    ij = np.array(pairs, dtype=int)
    rel = se2.between(lasers[ij[:, 0]], lasers[ij[:, 1]])
    return np.column_stack([stamps[ij[:, 0]], stamps[ij[:, 1]], rel])


def _gzip_bytes(text: str) -> bytes:
    buf = io.BytesIO()
    # mtime=0 and no file name: the compressed bytes depend on the content only
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as gz:
        gz.write(text.encode("utf-8"))
    return buf.getvalue()


def relations_text(relations: np.ndarray) -> str:
    lines = ["# t1 t2 x y z roll pitch yaw: pose of the laser at t2 in the frame of the laser at t1"]
    for t1, t2, x, y, th in relations.tolist():
        lines.append(f"{t1:.6f} {t2:.6f} {x:.6f} {y:.6f} 0.000000 0.000000 0.000000 {th:.6f}")
    return "\n".join(lines) + "\n"


def labels_text(log: SimLog) -> str:
    lines = [f"# rsm_graph simulated mover labels: world {log.world}, beams {log.lidar.beams}",
             "# stamp, then the indices of the beams whose return came from a moving body"]
    for t, row in zip(log.stamps.tolist(), log.on_mover):
        lines.append(" ".join([f"{t:.6f}"] + [str(i) for i in np.flatnonzero(row)]))
    return "\n".join(lines) + "\n"


def read_labels(path, n_beams: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``.movers.txt.gz`` file → (stamps (N,), on_mover (N, B) bool)."""
    from ..errors import InputError

    path = Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    stamps, rows = [], []
    try:
        with opener(path, "rt", encoding="utf-8") as fh:
            for lineno, line in enumerate(fh, 1):
                if line.startswith("#"):
                    if n_beams is None and "beams" in line:
                        n_beams = int(line.rsplit("beams", 1)[1].split()[0])
                    continue
                parts = line.split()
                if not parts:
                    continue
                try:
                    stamps.append(float(parts[0]))
                    rows.append([int(p) for p in parts[1:]])
                except ValueError:
                    raise InputError(path, "expected a stamp followed by beam indices", line=lineno) from None
    except (OSError, EOFError) as exc:
        raise InputError(path, f"cannot read mover labels: {exc}") from None
    if n_beams is None:
        raise InputError(path, "the number of beams is not stated (no '# ... beams N' header)")
    mask = np.zeros((len(rows), n_beams), bool)
    for k, idx in enumerate(rows):
        if idx and (min(idx) < 0 or max(idx) >= n_beams):
            raise InputError(path, f"beam index out of range 0..{n_beams - 1} for stamp {stamps[k]}")
        mask[k, idx] = True
    return np.asarray(stamps), mask


def to_scans(log: SimLog) -> list:
    """The log as :class:`rsm_graph.io.scan.Scan` objects (what a reader of the written log returns)."""
    from ..io.scan import make_scan

    lid = log.lidar
    a = lid.angles()
    return [make_scan(t, r, a[0], a[1] - a[0], lid.range_min, lid.range_max, odom=o,
                      laser_offset=lid.offset_pose(), index=k)
            for k, (t, r, o) in enumerate(zip(log.stamps.tolist(), log.ranges, log.odom))]


def output_paths(out_dir, name: str) -> dict[str, Path]:
    out = Path(out_dir)
    return {"log": out / f"{name}.clf.gz", "gt": out / f"{name}.gt.tum", "gt_base": out / f"{name}.gt_base.tum",
            "relations": out / f"{name}.relations", "labels": out / f"{name}.movers.txt.gz"}


def write_log(log: SimLog, out_dir, name: str = "sim") -> dict[str, Path]:
    """Write the CARMEN log, ground truth, relations and mover labels (each file atomically)."""
    from ..io.carmen import write_carmen
    from ..io.tum import write_tum

    paths = output_paths(out_dir, name)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    write_carmen(paths["log"], to_scans(log), range_decimals=3)
    write_tum(paths["gt"], log.stamps, log.laser_truth())
    write_tum(paths["gt_base"], log.stamps, log.truth)
    write_bytes(paths["relations"], relations_text(log.relations).encode("utf-8"))
    write_bytes(paths["labels"], _gzip_bytes(labels_text(log)))
    return paths


def simulate(world: World, config: SimConfig = SimConfig(), seed: int = 0, out_dir=None,
             name: str = "sim") -> tuple[SimLog, dict[str, Path]]:
    """:func:`generate` then, when ``out_dir`` is given, :func:`write_log`."""
    log = generate(world, config, seed)
    return log, (write_log(log, out_dir, name) if out_dir is not None else {})
