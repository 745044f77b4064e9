"""An independent reference reader for the radish bags: rosbags' own deserializer and nothing of ours.

Tests that check our reader or our metric against "what anyone else would get" use it, each with its own
interpolation, so that a bug in rsm_graph.io cannot cancel out on both sides.
"""
from __future__ import annotations

import math

import numpy as np


def scan_stamps_and_odometry(bag):
    """(/scan header stamps, /odom header stamps sorted, /odom poses (x, y, yaw) in that order)."""
    from rosbags.highlevel import AnyReader

    scan_t, odom_t, odom = [], [], []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/scan", "/odom")]
        for c, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, c.msgtype)
            t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            if c.topic == "/scan":
                scan_t.append(t)
            else:
                q = m.pose.pose.orientation
                odom_t.append(t)
                odom.append((m.pose.pose.position.x, m.pose.pose.position.y, 2 * math.atan2(q.z, q.w)))
    odom_t, odom = np.array(odom_t), np.array(odom)
    order = np.argsort(odom_t, kind="stable")
    return np.array(scan_t), odom_t[order], odom[order]
