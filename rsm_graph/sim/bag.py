"""A simulated log as a ROS 2 bag (SQLite 3 or MCAP storage) through ``rosbags``: ``/scan``
(sensor_msgs/LaserScan, frame ``laser``), ``/odom`` (nav_msgs/Odometry, ``odom`` → ``base_link``) and
``/tf_static`` (``base_link`` → ``laser``, the mounting offset), as a ROS 2 robot would record them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.ros2_bag import write_bag_folder, yaw_quaternion


def _stamp(typestore, t: float):
    sec = int(np.floor(t))
    return typestore.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))


def _header(typestore, t: float, frame: str):
    return typestore.types["std_msgs/msg/Header"](stamp=_stamp(typestore, t), frame_id=frame)


def write_ros2_bag(log, path, storage: str = "sqlite3") -> Path:
    """Write ``log`` (a :class:`~rsm_graph.sim.simulate.SimLog`) as the ROS 2 bag folder ``path``, atomically."""
    return write_bag_folder(path, storage, lambda writer, ts: _write(log, writer, ts))


def _write(log, writer, ts) -> None:
    T = ts.types
    lid = log.lidar
    angles = lid.angles()
    empty6 = np.zeros(36)
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    c_scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
    c_odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
    c_tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
    ox, oy, oth = lid.offset_pose()
    t0 = float(log.stamps[0])
    tf = T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
        header=_header(ts, t0, "base_link"), child_frame_id="laser",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(ox), y=float(oy), z=0.0),
            rotation=yaw_quaternion(ts.types, float(oth))))])
    writer.write(c_tf, int(round(t0 * 1e9)), bytes(ts.serialize_cdr(tf, tf.__msgtype__)))
    for t, ranges, odom in zip(log.stamps.tolist(), log.ranges, log.odom):
        ns = int(round(t * 1e9))
        scan = T["sensor_msgs/msg/LaserScan"](
            header=_header(ts, t, "laser"), angle_min=float(angles[0]), angle_max=float(angles[-1]),
            angle_increment=float(angles[1] - angles[0]), time_increment=0.0,
            scan_time=1.0 / lid.rate_hz, range_min=float(lid.range_min), range_max=float(lid.range_max),
            ranges=np.asarray(ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
        writer.write(c_scan, ns, bytes(ts.serialize_cdr(scan, scan.__msgtype__)))
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(odom[0]), y=float(odom[1]), z=0.0),
            orientation=yaw_quaternion(ts.types, float(odom[2])))
        msg = T["nav_msgs/msg/Odometry"](
            header=_header(ts, t, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=empty6),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=empty6))
        writer.write(c_odom, ns, bytes(ts.serialize_cdr(msg, msg.__msgtype__)))
