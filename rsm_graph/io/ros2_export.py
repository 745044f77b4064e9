"""A run's scans and estimated poses as a ROS 2 bag folder (SQLite 3 or MCAP storage), through ``rosbags``.

Topics, as a ROS 2 mapping tool expects them from a localised robot:

* ``/scan`` — sensor_msgs/LaserScan, frame ``laser``: the log's scans (ranges as float32, the message's
  type; beam geometry, range_min/max as read).
* ``/tf`` — tf2_msgs/TFMessage, ``map`` → ``base_link`` at every scan stamp: the estimated base pose.
* ``/tf_static`` — ``base_link`` → ``laser``: the laser offset (one message, at the first stamp).
* ``/odom`` — nav_msgs/Odometry ``odom`` → ``base_link``: the log's wheel odometry at each scan, when the
  log has it (not on /tf, so the tree stays map → base_link → laser).
* ``/path`` — nav_msgs/Path in ``map``: every estimated base pose, one message at the last stamp.

Message stamps and the bag's receive times are the scan stamps (ns).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .ros2_bag import write_bag_folder, yaw_quaternion
MAP, BASE, LASER, ODOM = "map", "base_link", "laser", "odom"


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def _time(T, t: float):
    ns = _ns(t)
    return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(T, t: float, frame: str):
    return T["std_msgs/msg/Header"](stamp=_time(T, t), frame_id=frame)


def _transform(T, t: float, parent: str, child: str, pose):
    x, y, th = (float(v) for v in pose)
    return T["geometry_msgs/msg/TransformStamped"](
        header=_header(T, t, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=yaw_quaternion(T, th)))


def _pose(T, pose):
    x, y, th = (float(v) for v in pose)
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                       orientation=yaw_quaternion(T, th))


def write_scan_bag(path, scans, base_poses, storage: str = "sqlite3") -> Path:
    """Write ``scans`` with their estimated world_T_base ``base_poses`` (N, 3) as the ROS 2 bag folder
    ``path``, atomically (the folder appears complete or not at all)."""
    if len(scans) != len(base_poses) or not len(scans):
        raise ValueError("write_scan_bag: need one pose per scan and at least one scan")
    bases = np.asarray(base_poses, float)
    return write_bag_folder(path, storage, lambda w, ts: _write(w, scans, bases, ts))


def _write(w, scans, bases, ts) -> None:
    T = ts.types
    ser = ts.serialize_cdr
    cov = np.zeros(36)
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
    c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
    c_static = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
    c_odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts) \
        if any(s.odom is not None for s in scans) else None
    c_path = w.add_connection("/path", "nav_msgs/msg/Path", typestore=ts)
    t0 = scans[0].stamp
    static = T["tf2_msgs/msg/TFMessage"](transforms=[_transform(T, t0, BASE, LASER, scans[0].laser_offset)])
    w.write(c_static, _ns(t0), bytes(ser(static, static.__msgtype__)))
    for scan, base in zip(scans, bases):
        t, ns = scan.stamp, _ns(scan.stamp)
        a = scan.angles
        inc = float(a[1] - a[0]) if len(a) > 1 else 0.0
        msg = T["sensor_msgs/msg/LaserScan"](
            header=_header(T, t, LASER), angle_min=float(a[0]), angle_max=float(a[-1]), angle_increment=inc,
            time_increment=float(scan.duration / max(len(a) - 1, 1)), scan_time=0.0,
            range_min=float(scan.range_min), range_max=float(scan.range_max),
            ranges=np.asarray(scan.ranges, dtype=np.float32),
            intensities=np.zeros(0, np.float32) if scan.intensities is None
            else np.asarray(scan.intensities, dtype=np.float32))
        w.write(c_scan, ns, bytes(ser(msg, msg.__msgtype__)))
        tf = T["tf2_msgs/msg/TFMessage"](transforms=[_transform(T, t, MAP, BASE, base)])
        w.write(c_tf, ns, bytes(ser(tf, tf.__msgtype__)))
        if c_odom is not None and scan.odom is not None:
            od = T["nav_msgs/msg/Odometry"](
                header=_header(T, t, ODOM), child_frame_id=BASE,
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(T, scan.odom), covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov))
            w.write(c_odom, ns, bytes(ser(od, od.__msgtype__)))
    tl = scans[-1].stamp
    poses = [T["geometry_msgs/msg/PoseStamped"](header=_header(T, s.stamp, MAP), pose=_pose(T, b))
             for s, b in zip(scans, bases)]
    p = T["nav_msgs/msg/Path"](header=_header(T, tl, MAP), poses=poses)
    w.write(c_path, _ns(tl), bytes(ser(p, p.__msgtype__)))
