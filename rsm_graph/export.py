"""A finished run's poses handed to other tools: `rsm-graph export RUN_DIR --to FORMAT OUT`.

The run folder records what export needs: ``report.json`` names the log(s) the run read (absolute paths)
and the sensor section of its config (scan topic, beam spacing, range max, laser offset, ...), and
``trajectory.tum`` holds the pose of every scan the run used. Export reads the log again with those
settings and pairs its scans with the trajectory by stamp; a log whose scans are not the run's (moved,
replaced, edited) is refused with one line rather than paired wrongly.

Formats (:data:`FORMATS`):

* ``carmen`` — a corrected CARMEN log, as the classic SLAM-corrected Radish logs are: the log's own scans
  as ROBOTLASER1 lines whose robot pose is the estimated base pose and whose laser pose is the estimated
  laser pose (and a PARAM line with the laser offset). By default only the keyframe scans are written
  (like the classic logs, and the scans the run's map.pgm is made of); ``scans="all"`` writes every scan.
* ``ros2`` / ``mcap`` — a ROS 2 bag folder (SQLite 3 / MCAP storage, :mod:`rsm_graph.io.ros2_export`).
* ``kitti`` — a folder with ``poses.txt`` (KITTI 3×4 rows) and ``times.txt`` (one stamp per line).
* ``csv`` (``stamp,x,y,theta``) and ``tum`` — one file.

Trajectory formats hold laser poses (as ``trajectory.tum``) unless ``frame="base"``.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import se2
from .errors import InputError, UsageError

FORMATS = ("carmen", "ros2", "mcap", "kitti", "csv", "tum")


@dataclass(frozen=True)
class RunRecord:
    """What a run folder says about its run."""
    run_dir: Path
    logs: tuple  # Path of each log the run read, in reading order
    sensor: dict  # the run config's sensor section
    skip_bad: bool  # the run skipped malformed records (re-read the same way)
    stamps: np.ndarray  # (N,) every scan of trajectory.tum
    poses: np.ndarray  # (N, 3) world_T_laser
    keyframe_stamps: np.ndarray


@dataclass(frozen=True)
class ExportSummary:
    format: str
    out: Path
    scans: int  # scans (or poses) written
    frame: str


def open_run(run_dir, logs=None) -> RunRecord:
    """Read a run folder; ``logs`` replaces the log paths it records (a log that was moved)."""
    from .io.tum import read_tum

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: no such run folder")
    report_path = run_dir / "report.json"
    if report_path.is_file() and (run_dir / "session_1").is_dir() and not (run_dir / "trajectory.tum").is_file():
        raise UsageError(f"{run_dir}: a run of several sessions; export one of its session_K folders")
    for name in ("report.json", "trajectory.tum"):
        if not (run_dir / name).is_file():
            raise UsageError(f"{run_dir}: not the output folder of `rsm-graph run` (no {name})")
    try:
        report = json.loads(report_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(report_path, f"cannot be read as JSON ({exc})") from None
    recorded = report.get("logs") or ([report["log"]] if report.get("log") else [])
    if logs:
        paths = tuple(Path(p) for p in logs)
    elif recorded:
        paths = tuple(Path(p) for p in recorded)
    else:
        raise InputError(report_path, "names no log (key 'log'); give it with --log PATH")
    for p in paths:
        if not p.exists():
            how = "" if logs else " (moved or deleted?); give its present place with --log PATH"
            raise UsageError(f"{p}: the run's log is not there{how}")
    stamps, poses = read_tum(run_dir / "trajectory.tum")
    kf = run_dir / "keyframes.tum"
    kf_stamps = read_tum(kf)[0] if kf.is_file() else stamps
    sensor = dict((report.get("config") or {}).get("sensor") or {})
    return RunRecord(run_dir, paths, sensor, bool(report.get("skipped_malformed")), stamps, poses, kf_stamps)


def read_run_scans(run: RunRecord) -> list:
    """The run's scans, read again from its log(s) with its sensor settings, one per trajectory pose."""
    from .io.scans import read_scans, with_sensor_facts

    s = run.sensor
    scans = []
    for path in run.logs:
        reader = read_scans(path, scan_topic=s.get("scan_topic"), odom_topic=s.get("odom_topic"),
                            skip_bad=run.skip_bad, beam_spacing_deg=s.get("beam_spacing_deg"),
                            range_max=s.get("range_max"), check_stamps=s.get("check_stamps", True))
        scans.extend(with_sensor_facts(reader, s.get("laser_offset"), s.get("scan_duration")))
    stamps = np.array([sc.stamp for sc in scans])
    where = ", ".join(str(p) for p in run.logs)
    if len(stamps) != len(run.stamps) or not np.array_equal(stamps, run.stamps):
        raise UsageError(
            f"{where}: its {len(stamps)} scans (stamps {_span(stamps)}) are not the {len(run.stamps)} scans of "
            f"the run in {run.run_dir} (stamps {_span(run.stamps)}): the log changed or is not the run's log")
    return scans


def _span(stamps) -> str:
    return f"{float(stamps[0]):.3f} to {float(stamps[-1]):.3f}" if len(stamps) else "none"


def base_poses(scans, laser_poses) -> np.ndarray:
    """world_T_base of each scan: its laser pose ∘ base_T_laser⁻¹."""
    return np.array([se2.compose(p, se2.inverse(s.laser_offset)) for s, p in zip(scans, laser_poses)])


def check_format(fmt: str) -> str:
    f = str(fmt).lower()
    if f not in FORMATS:
        raise UsageError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return f


def export_run(run_dir, fmt: str, out, logs=None, scans: str | None = None, frame: str = "laser") -> ExportSummary:
    """Write the run in ``run_dir`` as ``fmt`` to ``out`` (atomically); see the module docstring."""
    from .atomic import atomic_directory
    from .io.carmen import write_carmen
    from .io.csvio import write_csv
    from .io.kitti import write_kitti
    from .io.tum import write_tum

    fmt = check_format(fmt)
    if frame not in ("laser", "base"):
        raise UsageError(f"frame must be laser or base, not {frame!r}")
    scans = scans or ("keyframes" if fmt == "carmen" else "all")
    if scans not in ("all", "keyframes"):
        raise UsageError(f"scans must be all or keyframes, not {scans!r}")
    run = open_run(run_dir, logs)
    all_scans = read_run_scans(run)
    keep = np.ones(len(all_scans), bool) if scans == "all" else np.isin(run.stamps, run.keyframe_stamps)
    chosen = [s for s, k in zip(all_scans, keep) if k]
    lasers = run.poses[keep]
    bases = base_poses(chosen, lasers)
    stamps = run.stamps[keep]
    out = Path(out)
    traj = bases if frame == "base" else lasers
    if fmt == "carmen":
        import dataclasses

        corrected = [dataclasses.replace(s, odom=se2.canonical(b)) for s, b in zip(chosen, bases)]
        write_carmen(out, corrected, fmt="ROBOTLASER1", range_decimals=None)
    elif fmt in ("ros2", "mcap"):
        from .io.ros2_export import write_scan_bag

        write_scan_bag(out, chosen, bases, storage="mcap" if fmt == "mcap" else "sqlite3")
    elif fmt == "kitti":
        with atomic_directory(out, "export-kitti") as tmp:
            write_kitti(tmp / "poses.txt", traj, stamps=stamps, stamps_path=tmp / "times.txt")
    elif fmt == "csv":
        write_csv(out, stamps, traj)
    else:
        write_tum(out, stamps, traj)
    return ExportSummary(fmt, out, len(chosen), frame)


def check_export_output(out, fmt: str, run_dir, logs=()) -> None:
    """Refuse, before any work, an output path that would replace an input or cannot be written."""
    from .atomic import check_output_location, check_replaceable

    fmt = check_format(fmt)
    out = Path(out)
    inputs = [Path(run_dir)] + [Path(p) for p in logs]
    for p in inputs:
        if out.exists() and p.exists() and os.path.samefile(out, p):
            raise UsageError(f"{out}: is an input of this command; choose another output path")
        if p.exists() and p.is_dir() and _inside(out, p):
            raise UsageError(f"{out}: is inside the input folder {p}; choose another output path")
    if fmt in ("kitti", "ros2", "mcap"):
        check_replaceable(out, "export-kitti" if fmt == "kitti" else "ros2-bag", inputs=tuple(inputs))
    else:
        if out.is_dir():
            raise UsageError(f"{out}: is a folder; give a file name")
        check_output_location(out)


def _inside(inner: Path, outer: Path) -> bool:
    try:
        inner.absolute().resolve().relative_to(outer.absolute().resolve())
        return True
    except ValueError:
        return False


def describe(summary: ExportSummary) -> str:
    what = {"carmen": "corrected CARMEN log", "ros2": "ROS 2 bag (SQLite 3)", "mcap": "ROS 2 bag (MCAP)",
            "kitti": "KITTI poses.txt + times.txt", "csv": "CSV trajectory", "tum": "TUM trajectory"}[summary.format]
    frame = "" if summary.format in ("carmen", "ros2", "mcap") else f", {summary.frame} poses"
    return f"wrote {summary.scans} scans as a {what}{frame} to {summary.out}"

