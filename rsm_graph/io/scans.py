"""``read_scans``: one stream of :class:`~rsm_graph.io.scan.Scan` from any supported log.

Formats are detected by suffix and then by content: ``.clf``/``.log`` (plain or ``.gz``) are CARMEN,
``.bag`` ROS1, ``.mcap`` MCAP, a folder with ``metadata.yaml`` a ROS2 bag; any other file is sniffed
(ROS1 magic ``#ROSBAG V2.0``, MCAP magic, or a first line of CARMEN keywords, gzipped or not).

The stream is lazy: a log is never loaded whole. ``len(reader)`` is available when the format stores
the count (bags: from their index, without reading messages); for CARMEN it costs one quick pass over
the lines (:func:`count_scans` does the same for any log). After (or during) the loop,
``reader.stats`` (:class:`~rsm_graph.io.stats.ReadStats`) tells what was read: topics, counts, the
laser offset source and how many malformed records ``skip_bad`` skipped.

Stamps must increase strictly from scan to scan; a duplicate or backwards stamp is an error naming the
line or message (``skip_bad`` skips such scans instead). Some SLAM-corrected CARMEN logs in the wild
carry no usable clock (every stamp printed as ``1.13486e+09`` or ``0``): read those with
``check_stamps=False``, which keeps the file order.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from ..errors import InputError
from . import carmen, rosbag
from ._text import check_readable, open_text
from .scan import Scan
from .stats import ReadStats

ROS1_MAGIC = b"#ROSBAG V2.0"
MCAP_MAGIC = b"\x89MCAP"
CARMEN_SUFFIXES = (".clf", ".log", ".carmen", ".txt")


def detect_format(path: str | os.PathLike) -> str:
    """'carmen', 'rosbag1', 'rosbag2' or 'mcap' (raises InputError for anything else)."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such file or folder")
    if p.is_dir():
        if rosbag.is_ros2_folder(p):
            return "rosbag2"
        raise InputError(p, "is a folder but not a ROS2 bag (no metadata.yaml)")
    with open(p, "rb") as fh:
        head = fh.read(16)
    if not head:
        raise InputError(p, "empty file")
    if head.startswith(ROS1_MAGIC):
        return "rosbag1"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    name = p.name.lower()
    stem = name[:-3] if name.endswith(".gz") else name
    if p.suffix.lower() == ".bag":
        raise InputError(p, "has a .bag suffix but is not a ROS1 bag (no '#ROSBAG V2.0' header)")
    if stem.endswith(CARMEN_SUFFIXES) or _first_line_is_carmen(p):
        return "carmen"
    return _unknown(p)


def _unknown(p: Path):
    raise InputError(p, "unrecognised log format (expected a CARMEN log .clf/.log[.gz], a ROS1 .bag, "
                        "a ROS2 bag folder or an .mcap file)")


def _first_line_is_carmen(p: Path) -> bool:
    with open_text(p) as lines:
        for line in lines:
            if line.strip():
                return carmen.looks_like_carmen(line.strip())
    raise InputError(p, "empty file (no lines)")


class ScanReader:
    """Iterator over the scans of a log; see the module docstring. Made by :func:`read_scans`."""

    def __init__(self, path, scan_topic=None, odom_topic=None, skip_bad=False, beam_spacing_deg=None,
                 range_max=None, check_stamps=True):
        self.path = Path(path)
        self.format = detect_format(self.path)
        self.scan_topic, self.odom_topic = scan_topic, odom_topic
        self.skip_bad, self.check_stamps = skip_bad, check_stamps
        self.beam_spacing_deg, self.range_max = beam_spacing_deg, range_max
        self.stats = ReadStats(format=self.format)
        self._it = None
        self._len = None

    def _stream(self) -> Iterator[Scan]:
        kw = dict(skip_bad=self.skip_bad, beam_spacing_deg=self.beam_spacing_deg, range_max=self.range_max,
                  stats=self.stats)
        if self.format == "carmen":
            if self.odom_topic not in (None, "ODOM"):
                raise InputError(self.path, f"CARMEN logs have no odometry topic {self.odom_topic!r} "
                                            "(odometry is the pose in the laser line, or ODOM lines)")
            src = carmen.read_carmen(self.path, scan_topic=self.scan_topic, **kw)
        else:
            src = rosbag.read_bag(self.path, scan_topic=self.scan_topic, odom_topic=self.odom_topic, **kw)
        where = "line" if self.format == "carmen" else "message"
        prev = None
        produced = 0
        for scan in src:
            if self.check_stamps and prev is not None and not scan.stamp > prev:
                what = "the same as" if scan.stamp == prev else "before"
                err = InputError(self.path, f"scan stamp {scan.stamp!r} is {what} the previous scan's "
                                            f"({prev!r}); stamps must increase (a log without a usable clock: "
                                            f"--no-check-stamps, or sensor.check_stamps: false in a config)",
                                 line=scan.index, what=where)
                if not self.skip_bad:
                    raise err
                self.stats.skip(err)
                continue
            prev = scan.stamp
            produced += 1
            yield scan
        if produced == 0 and self.stats.skipped == 0:
            topic = self.stats.scan_topic
            raise InputError(self.path, "no laser scans found" + (f" (on {topic})" if topic else
                                                                   " (no FLASER/ROBOTLASER/RAWLASER lines)"))

    def __iter__(self):
        return self

    def __next__(self) -> Scan:
        if self._it is None:
            self._it = self._stream()
        return next(self._it)

    def close(self):
        """Stop early and release the file (a bag reader otherwise stays open until garbage-collected)."""
        if self._it is not None:
            self._it.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __len__(self) -> int:
        """Scans in the log (before any skipping): bag index, or one pass over a text log."""
        if self._len is None:
            self._len = count_scans(self.path, self.scan_topic)
        return self._len


def read_scans(path: str | os.PathLike, scan_topic: str | None = None, odom_topic: str | None = None,
               skip_bad: bool = False, *, beam_spacing_deg: float | None = None,
               range_max: float | None = None, check_stamps: bool = True) -> ScanReader:
    """Stream the scans of a CARMEN log or ROS bag (see the module docstring).

    ``scan_topic``: a bag topic or a CARMEN laser message (FLASER, ROBOTLASER1, RAWLASER1, ...); found
    automatically when unambiguous. ``beam_spacing_deg`` replaces the stored beam spacing (angles become
    ``angle_min + i·spacing``; see the README on the 180-beam Freiburg scans). ``range_max`` replaces the
    stored maximum range used for ``Scan.valid``.
    """
    return ScanReader(path, scan_topic=scan_topic, odom_topic=odom_topic, skip_bad=skip_bad,
                      beam_spacing_deg=beam_spacing_deg, range_max=range_max, check_stamps=check_stamps)


def with_sensor_facts(scans: Iterable[Scan], laser_offset=None, scan_duration: float | None = None):
    """The scans with the sensor facts a config states in place of the log's: ``laser_offset``
    base_T_laser as (x m, y m, θ degrees), ``scan_duration`` the sweep time in seconds (None: as read)."""
    offset = None
    if laser_offset is not None:
        offset = np.array([laser_offset[0], laser_offset[1], np.radians(laser_offset[2])], dtype=float)
        offset.flags.writeable = False
    if offset is None and scan_duration is None:
        yield from scans
        return
    for scan in scans:
        changes = {}
        if offset is not None:
            changes["laser_offset"] = offset
        if scan_duration is not None:
            changes["duration"] = float(scan_duration)
        yield dataclasses.replace(scan, **changes)


def count_scans(path: str | os.PathLike, scan_topic: str | None = None) -> int:
    """Scan count for a progress bar: from the index of a bag, by counting laser lines of a CARMEN log."""
    fmt = detect_format(path)
    if fmt != "carmen":
        return rosbag.bag_scan_count(path, scan_topic)
    laser = scan_topic.upper() if scan_topic else (carmen.peek_laser_types(path) or [None])[0]
    if laser is None:
        return 0
    prefix = laser + " "
    n = 0
    with open_text(check_readable(path)) as lines:
        for line in lines:
            if line.startswith(prefix):
                n += 1
    return n
