"""ROS bags (ROS1 ``.bag``, ROS2 bag folders, ``.mcap`` files) through the ``rosbags`` package.

``sensor_msgs/LaserScan`` on the scan topic, ``nav_msgs/Odometry`` on the odometry topic, both found
automatically when the bag has exactly one topic of that type. The scan stamp is the LaserScan header
stamp; the odometry pose (header stamps) is interpolated at it in the same streaming pass
(:mod:`rsm_graph.io._odom`). base_T_laser is the chain of ``/tf_static`` transforms from the odometry's
``child_frame_id`` to the scan's ``frame_id``, projected to the plane (identity when there is no such
chain; ``ReadStats.laser_offset_source`` says which).

ROS1 LaserScan and Odometry messages are decoded with ``struct``/NumPy straight from their fixed ROS1
layout: about 4x faster than ``rosbags``' generic deserializer, which builds an object for every field
(0.05 s vs 0.20 s for the 13 885 messages of fr079). A test checks the result against the deserializer.
"""
from __future__ import annotations

import math
import os
import struct
from collections import deque
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import InputError
from ._odom import OdomInterpolator
from .scan import Scan, make_scan
from .stats import ReadStats

LASERSCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
_U32 = struct.Struct("<I")
_HDR = struct.Struct("<III")
_SCAN7 = struct.Struct("<7f")


# ------------------------------------------------------------------------------- ROS1 fast decoding

def _ros1_header(raw, off=0):
    _seq, sec, nsec = _HDR.unpack_from(raw, off)
    (n,) = _U32.unpack_from(raw, off + 12)
    frame = bytes(raw[off + 16:off + 16 + n]).decode("utf-8", "replace")
    return sec + nsec * 1e-9, frame, off + 16 + n


def decode_laserscan_ros1(raw) -> dict:
    stamp, frame, off = _ros1_header(raw)
    amin, amax, inc, ti, _st, rmin, rmax = _SCAN7.unpack_from(raw, off)
    off += 28
    (n,) = _U32.unpack_from(raw, off)
    ranges = np.frombuffer(raw, dtype="<f4", count=n, offset=off + 4)
    off += 4 + 4 * n
    (m,) = _U32.unpack_from(raw, off)
    inten = np.frombuffer(raw, dtype="<f4", count=m, offset=off + 4) if m else None
    return dict(stamp=stamp, frame=frame, angle_min=amin, angle_max=amax, angle_increment=inc,
                time_increment=ti, range_min=rmin, range_max=rmax, ranges=ranges, intensities=inten)


def decode_odometry_ros1(raw) -> tuple[float, str, tuple]:
    """→ (stamp, child_frame_id, (x, y, yaw))."""
    stamp, _frame, off = _ros1_header(raw)
    (n,) = _U32.unpack_from(raw, off)
    child = bytes(raw[off + 4:off + 4 + n]).decode("utf-8", "replace")
    x, y, _z, qx, qy, qz, qw = struct.unpack_from("<7d", raw, off + 4 + n)
    return stamp, child, (x, y, _yaw(qx, qy, qz, qw))


def _yaw(qx, qy, qz, qw) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _stamp(header) -> float:
    s = header.stamp
    return s.sec + s.nanosec * 1e-9


def decode_laserscan_msg(msg) -> dict:
    inten = np.asarray(msg.intensities, dtype=float)
    return dict(stamp=_stamp(msg.header), frame=msg.header.frame_id, angle_min=msg.angle_min,
                angle_max=msg.angle_max, angle_increment=msg.angle_increment,
                time_increment=msg.time_increment, range_min=msg.range_min,
                range_max=msg.range_max, ranges=np.asarray(msg.ranges), intensities=inten if inten.size else None)


def decode_odometry_msg(msg) -> tuple[float, str, tuple]:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return _stamp(msg.header), msg.child_frame_id, (p.x, p.y, _yaw(q.x, q.y, q.z, q.w))


# ------------------------------------------------------------------------------------- the reader

def is_ros2_folder(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").exists()


class _Bag:
    """An open AnyReader. rosbags tells ROS1 from ROS2 by the suffix alone, so a bag under another name
    is opened through a temporary symlink with the suffix its content calls for."""

    def __init__(self, path: Path):
        import tempfile

        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self._tmp = None
        target = path
        if path.is_file():
            with open(path, "rb") as fh:
                head = fh.read(16)
            want = ".bag" if head.startswith(b"#ROSBAG V2.0") else (".mcap" if head.startswith(b"\x89MCAP") else None)
            if want and path.suffix != want:
                self._tmp = tempfile.TemporaryDirectory(prefix="rsm_graph_bag_")
                target = Path(self._tmp.name) / f"log{want}"
                target.symlink_to(path.absolute())
        try:
            # ROS1 bags embed their message definitions; ROS2 bags may not, hence the default store
            store = None if target.suffix == ".bag" else get_typestore(Stores.LATEST)
            self.reader = AnyReader([target], default_typestore=store)
            self.reader.open()
        except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
            self.close()
            raise InputError(path, f"cannot read bag: {exc}") from None

    def close(self):
        reader = getattr(self, "reader", None)
        if reader is not None and reader.stack is not None:
            reader.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


def topics_of(reader) -> dict[str, tuple[str, int]]:
    """topic → (message type, message count)."""
    return {t: (info.msgtype, info.msgcount) for t, info in reader.topics.items()}


def _choose_topic(path, topics, wanted, msgtype, kind, required):
    cands = sorted(t for t, (ty, _n) in topics.items() if ty == msgtype)
    if wanted is not None:
        if wanted not in topics:
            raise InputError(path, f"no topic {wanted!r} in the bag; {kind} topics: {', '.join(cands) or 'none'} "
                                   f"(all topics: {', '.join(sorted(topics))})")
        if topics[wanted][0] != msgtype:
            raise InputError(path, f"topic {wanted!r} has type {topics[wanted][0]}, expected {msgtype}")
        return wanted
    if len(cands) == 1:
        return cands[0]
    if not cands:
        if required:
            raise InputError(path, f"no {msgtype} topic in the bag (topics: {', '.join(sorted(topics)) or 'none'})")
        return None
    raise InputError(path, f"several {kind} topics, choose one with the topic option: {', '.join(cands)}")


def _static_transforms(reader) -> list[tuple[str, str, tuple]]:
    """(parent, child, planar (x, y, yaw)) of every /tf_static transform."""
    conns = [c for c in reader.connections if c.topic == "/tf_static" and c.msgtype == TFMESSAGE]
    out = []
    if not conns:  # rosbags reads *every* message when given no connections
        return out
    for conn, _t, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        for tr in msg.transforms:
            q, v = tr.transform.rotation, tr.transform.translation
            out.append((tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"),
                        (v.x, v.y, _yaw(q.x, q.y, q.z, q.w))))
    return out


def static_chain(transforms, source: str, target: str):
    """source_T_target through the static tree (walked both ways), or None when not connected."""
    from ..se2 import compose, inverse

    source, target = source.lstrip("/"), target.lstrip("/")
    if source == target:
        return np.zeros(3)
    edges: dict[str, list] = {}
    for parent, child, pose in transforms:
        p = np.asarray(pose, dtype=float)
        edges.setdefault(parent, []).append((child, p))
        edges.setdefault(child, []).append((parent, inverse(p)))
    seen = {source: np.zeros(3)}
    queue = deque([source])
    while queue:
        f = queue.popleft()
        for nxt, p in edges.get(f, []):
            if nxt not in seen:
                seen[nxt] = compose(seen[f], p)
                if nxt == target:
                    return seen[nxt]
                queue.append(nxt)
    return None


def _first_odom_child(reader, conns, ros1: bool) -> str | None:
    for conn, _t, raw in reader.messages(connections=conns):
        if ros1:
            return decode_odometry_ros1(raw)[1]
        return decode_odometry_msg(reader.deserialize(raw, conn.msgtype))[1]
    return None


def bag_scan_count(path: str | os.PathLike, scan_topic: str | None = None) -> int:
    """Number of scan messages, from the bag's index (no message is read)."""
    path = Path(path)
    bag = _Bag(path)
    try:
        topics = topics_of(bag.reader)
        return topics[_choose_topic(path, topics, scan_topic, LASERSCAN, "LaserScan", True)][1]
    finally:
        bag.close()


def read_bag(path: str | os.PathLike, scan_topic: str | None = None, odom_topic: str | None = None,
             skip_bad: bool = False, beam_spacing_deg: float | None = None, range_max: float | None = None,
             stats: ReadStats | None = None) -> Iterator[Scan]:
    """Stream the scans of a ROS bag with odometry interpolated at their stamps."""
    path = Path(path)
    stats = stats if stats is not None else ReadStats()
    bag = _Bag(path)
    reader = bag.reader
    try:
        ros1 = not reader.is2
        stats.format = "rosbag1" if ros1 else ("rosbag2" if path.is_dir() else "mcap")
        scan_t, odom_t = _select_topics(path, reader, scan_topic, odom_topic, stats)
        scan_conns = [c for c in reader.connections if c.topic == scan_t]
        odom_conns = [c for c in reader.connections if c.topic == odom_t]
        static = _static_transforms(reader)
        base = (_first_odom_child(reader, odom_conns, ros1) if odom_conns else None) or "base_link"
        spacing = None if beam_spacing_deg is None else math.radians(beam_spacing_deg)
        yield from _stream_scans(path, reader, ros1, scan_conns, odom_conns, _LaserOffsets(static, base, stats),
                                 skip_bad, spacing, range_max, stats)
    finally:
        bag.close()


def _select_topics(path, reader, scan_topic, odom_topic, stats: ReadStats) -> tuple[str, str | None]:
    """(scan topic, odometry topic or None), recording the bag's topics in ``stats``.

    The odometry topic is optional unless asked for by name: a bag without one yields scans without odometry.
    """
    topics = topics_of(reader)
    stats.topic_types = {t: ty for t, (ty, _n) in topics.items()}
    stats.messages.update({t: n for t, (_ty, n) in topics.items()})
    scan_t = _choose_topic(path, topics, scan_topic, LASERSCAN, "LaserScan", True)
    odom_t = _choose_topic(path, topics, odom_topic, ODOMETRY, "Odometry", odom_topic is not None)
    stats.scan_topic, stats.odom_topic = scan_t, odom_t
    return scan_t, odom_t


class _LaserOffsets:
    """base_T_laser per scan frame, from the static transform tree (identity when there is no chain).

    Looked up once per frame; ``stats.laser_offset_source`` records where the last new one came from.
    """

    def __init__(self, static, base: str, stats: ReadStats):
        self.static, self.base, self.stats = static, base, stats
        self.offsets: dict[str, np.ndarray] = {}

    def __call__(self, frame: str) -> np.ndarray:
        if frame not in self.offsets:
            base = self.base
            chain = static_chain(self.static, base, frame)
            if chain is None:
                self.stats.laser_offset_source = (f"identity (no /tf_static chain {base} → {frame})")
                chain = np.zeros(3)
            else:
                self.stats.laser_offset_source = f"/tf_static {base} → {frame}"
            self.offsets[frame] = chain
        return self.offsets[frame]


def _stream_scans(path, reader, ros1, scan_conns, odom_conns, offset_for, skip_bad, spacing, range_max,
                  stats: ReadStats) -> Iterator[Scan]:
    """The scans of the chosen connections in bag order, odometry interpolated when there is any.

    A malformed message is an :class:`InputError` naming its index (skipped and counted with ``skip_bad``);
    a corrupt bag is one too.
    """
    interp = OdomInterpolator() if odom_conns else None
    last_odom_t = None
    scan_ids = {c.id for c in scan_conns}
    index = -1
    try:
        for conn, _t, raw in reader.messages(connections=scan_conns + odom_conns):
            index += 1
            try:
                if conn.id in scan_ids:
                    d = _decode_scan(path, reader, conn, raw, ros1, index)
                    item = (d, offset_for(d["frame"]), index)
                    if interp is None:
                        stats.n_scans += 1
                        yield _scan_from(item, spacing, range_max, None)
                        continue
                    released = interp.add_scan(d["stamp"], item)
                else:
                    t, pose = _decode_odom(path, reader, conn, raw, ros1, index, last_odom_t)
                    last_odom_t = t
                    stats.n_odom += 1
                    released = interp.add_odom(t, pose)
            except InputError as err:
                if not skip_bad:
                    raise
                stats.skip(err)
                continue
            except (struct.error, ValueError, UnicodeDecodeError) as exc:
                err = InputError(path, f"malformed {conn.msgtype} message on {conn.topic}: {exc}",
                                 line=index, what="message")
                if not skip_bad:
                    raise err from None
                stats.skip(err)
                continue
            for item, pose in released:
                stats.n_scans += 1
                yield _scan_from(item, spacing, range_max, pose)
    except InputError:
        raise
    except Exception as exc:  # a corrupt chunk surfaces from inside rosbags while iterating
        if type(exc).__module__.startswith("rosbags") or isinstance(exc, (EOFError, OSError)):
            raise InputError(path, f"cannot read bag: {exc}", line=index + 1, what="message") from None
        raise
    if interp is not None:
        for item, pose in interp.finish():
            stats.n_scans += 1
            yield _scan_from(item, spacing, range_max, pose)


def _decode_scan(path, reader, conn, raw, ros1: bool, index: int) -> dict:
    """The fields of one LaserScan message, its stamp and beam geometry checked finite."""
    d = decode_laserscan_ros1(raw) if ros1 else decode_laserscan_msg(reader.deserialize(raw, conn.msgtype))
    _check_finite(path, index, conn.topic, stamp=d["stamp"], angle_min=d["angle_min"],
                  angle_increment=d["angle_increment"], range_min=d["range_min"])
    return d


def _decode_odom(path, reader, conn, raw, ros1: bool, index: int, last_odom_t):
    """(stamp, planar pose) of one Odometry message; stamps must not go backwards (the interpolation
    relies on it)."""
    t, _child, pose = decode_odometry_ros1(raw) if ros1 else decode_odometry_msg(
        reader.deserialize(raw, conn.msgtype))
    _check_finite(path, index, conn.topic, stamp=t, x=pose[0], y=pose[1], yaw=pose[2])
    if last_odom_t is not None and t < last_odom_t:
        raise InputError(path, f"odometry stamp {t!r} on {conn.topic} is before the previous "
                               f"one ({last_odom_t!r})", line=index, what="message")
    return t, pose


def _check_finite(path, index, topic, **values) -> None:
    """NaN/inf in a stamp, pose or beam geometry is a malformed message (ranges may be inf: no return)."""
    for name, v in values.items():
        if not math.isfinite(v):
            raise InputError(path, f"{name} on {topic} is not a finite number ({v!r})", line=index, what="message")


def _scan_from(item, spacing, range_max, odom) -> Scan:
    d, offset, index = item
    ranges = np.asarray(d["ranges"], dtype=float)
    inc = spacing if spacing is not None else d["angle_increment"]
    inten = d["intensities"]
    if inten is not None and inten.shape[0] != ranges.shape[0]:
        inten = None
    return make_scan(d["stamp"], ranges, d["angle_min"], inc, d["range_min"],
                     d["range_max"] if range_max is None else range_max, odom=odom, laser_offset=offset,
                     intensities=inten, index=index,
                     duration=float(d.get("time_increment", 0.0)) * max(ranges.shape[0] - 1, 0))

