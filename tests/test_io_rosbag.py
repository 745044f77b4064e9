"""ROS bags: synthetic ROS2/MCAP bags pin topic choice, /tf_static chains and odometry interpolation;
the real ROS1 bags check the fast decoder against rosbags' own deserializer."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rsm_graph import read_scans
from rsm_graph.errors import InputError
from rsm_graph.io import rosbag
from rsm_graph.io.scans import count_scans
from rsm_graph.se2 import compose, from_pose2, interpolate


def _quat(yaw):
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def write_ros2_bag(path: Path, scans_topics=("/scan",), odom=True, mcap=False, static=True,
                   scan_stamps=(1.05, 1.25, 1.45), odom_stamps=(1.0, 1.1, 1.2, 1.3, 1.4, 1.5),
                   time_increment=0.0, odom_pose=lambda t: (t, 0.0, t), angle_increment=0.5):
    """A tiny ROS2 bag: LaserScans (5 beams), odometry moving along x and turning, and /tf_static
    base_link → mount (x=0.1, yaw=π/2) → laser (x=0.05)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vec3, Quat, Pt = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Point"]

    def hdr(t, frame):
        return Header(stamp=Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9))), frame_id=frame)

    plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        scan_c = [w.add_connection(t, "sensor_msgs/msg/LaserScan", typestore=ts) for t in scans_topics]
        odom_c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts) if odom else None
        if static:
            tf_c = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
            trs = [T["geometry_msgs/msg/TransformStamped"](
                header=hdr(0.5, parent), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](translation=Vec3(x=x, y=0.0, z=0.3),
                                                           rotation=Quat(*_quat(yaw))))
                for parent, child, x, yaw in (("base_link", "mount", 0.1, math.pi / 2), ("mount", "laser", 0.05, 0.0))]
            msg = T["tf2_msgs/msg/TFMessage"](transforms=trs)
            w.write(tf_c, 0, ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
        # bag (receive) time is the running maximum of the stamps, so a stamp may go back in a message
        odom_recv = np.maximum.accumulate(np.asarray(odom_stamps if odom else (), dtype=float))
        events = ([(r, i, t, "odom") for i, (r, t) in enumerate(zip(odom_recv.tolist(), odom_stamps if odom else ()))]
                  + [(t, -1, t, "scan") for t in scan_stamps])
        for recv, _i, t, kind in sorted(events):
            ns = int(recv * 1e9)
            if kind == "odom":
                x, y, yaw = odom_pose(t)
                pose = T["geometry_msgs/msg/Pose"](position=Pt(x=x, y=y, z=0.0), orientation=Quat(*_quat(yaw)))
                pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36))
                tw = T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=Vec3(x=0.0, y=0.0, z=0.0),
                                                       angular=Vec3(x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36))
                m = T["nav_msgs/msg/Odometry"](header=hdr(t, "odom"), child_frame_id="base_link", pose=pwc, twist=tw)
                w.write(odom_c, ns, ts.serialize_cdr(m, "nav_msgs/msg/Odometry"))
            else:
                for c in scan_c:
                    m = T["sensor_msgs/msg/LaserScan"](
                        header=hdr(t, "laser"), angle_min=-1.0, angle_max=1.0, angle_increment=angle_increment,
                        time_increment=time_increment, scan_time=0.1, range_min=0.2, range_max=10.0,
                        ranges=np.array([1.0, 0.1, 10.0, np.nan, 3.0], dtype=np.float32),
                        intensities=np.array([], dtype=np.float32))
                    w.write(c, ns, ts.serialize_cdr(m, "sensor_msgs/msg/LaserScan"))
    return path


def test_sweep_duration_comes_from_time_increment(tmp_path):
    timed = list(read_scans(write_ros2_bag(tmp_path / "t", time_increment=0.0025)))
    untimed = list(read_scans(write_ros2_bag(tmp_path / "u")))
    assert [s.duration for s in timed] == pytest.approx([0.01] * 3)  # 5 beams: 4 increments
    assert [s.duration for s in untimed] == [0.0] * 3


@pytest.mark.parametrize("mcap", [False, True])
def test_ros2_bag_scans_odometry_and_static_chain(tmp_path, mcap):
    bag = write_ros2_bag(tmp_path / "b", mcap=mcap)
    src = next(bag.glob("*.mcap")) if mcap else bag
    r = read_scans(src)
    scans = list(r)
    assert r.format == ("mcap" if mcap else "rosbag2")
    assert [s.stamp for s in scans] == pytest.approx([1.05, 1.25, 1.45])
    s = scans[0]
    assert np.allclose(s.angles, [-1.0, -0.5, 0.0, 0.5, 1.0])
    assert s.valid.tolist() == [True, False, False, False, True]
    # the odometry at 1.05 lies halfway between the samples at 1.0 and 1.1, on SE(2)
    want = interpolate(np.array([1.0, 0, 1.0]), np.array([1.1, 0, 1.1]), 0.5)
    assert np.allclose(from_pose2(s.odom), want, atol=1e-9)
    # base_link → mount → laser, composed: (0.1, 0.05, π/2)
    assert np.allclose(from_pose2(s.laser_offset), compose([0.1, 0, math.pi / 2], [0.05, 0, 0]))
    assert "base_link → laser" in r.stats.laser_offset_source
    assert len(read_scans(src)) == 3 == count_scans(src)


def test_no_tf_static_gives_identity_offset_and_no_odom_gives_none(tmp_path):
    bag = write_ros2_bag(tmp_path / "b", static=False, odom=False)
    r = read_scans(bag)
    scans = list(r)
    assert all(s.odom is None for s in scans)
    assert np.allclose(from_pose2(scans[0].laser_offset), 0)


def test_topic_choice_and_errors_list_candidates(tmp_path):
    bag = write_ros2_bag(tmp_path / "b", scans_topics=("/front", "/rear"))
    with pytest.raises(InputError, match="several LaserScan topics.*: /front, /rear"):
        list(read_scans(bag))
    assert len(list(read_scans(bag, scan_topic="/rear"))) == 3
    with pytest.raises(InputError, match=r"no topic '/scan' in the bag; LaserScan topics: /front, /rear"):
        list(read_scans(bag, scan_topic="/scan"))
    with pytest.raises(InputError, match="has type sensor_msgs/msg/LaserScan, expected nav_msgs/msg/Odometry"):
        list(read_scans(bag, scan_topic="/rear", odom_topic="/front"))


def test_scan_before_first_and_after_last_odometry(tmp_path):
    bag = write_ros2_bag(tmp_path / "b", scan_stamps=(0.9, 1.6), odom_stamps=(1.0, 1.1))
    s0, s1 = list(read_scans(bag))
    assert np.allclose(from_pose2(s0.odom), [1.0, 0, 1.0])
    assert np.allclose(from_pose2(s1.odom), [1.1, 0, 1.1])


def test_not_a_bag_and_truncated_bag(tmp_path, shared_data):
    fake = tmp_path / "x.bag"
    fake.write_text("hello\n")
    with pytest.raises(InputError, match="not a ROS1 bag"):
        read_scans(fake)
    src = (shared_data / "radish/mit-csail/mit-csail.orig.bag").read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(src[: len(src) // 3])
    with pytest.raises(InputError, match="cut.bag"):
        list(read_scans(cut))


@pytest.mark.parametrize("bag, limit", [("mit-csail/mit-csail.orig.bag", None), ("aces/aces.orig.bag", 400),
                                        ("fr079/fr079.orig.bag", 400)])
def test_fast_ros1_decoder_equals_rosbags_deserializer(shared_data, bag, limit):
    from rosbags.highlevel import AnyReader

    with AnyReader([shared_data / "radish" / bag]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/scan", "/odom")]
        n = 0
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/scan":
                fast, ref = rosbag.decode_laserscan_ros1(raw), rosbag.decode_laserscan_msg(msg)
                assert fast["stamp"] == ref["stamp"] and fast["frame"] == ref["frame"]
                assert np.array_equal(fast["ranges"], ref["ranges"])
                for k in ("angle_min", "angle_increment", "time_increment", "range_min", "range_max"):
                    assert fast[k] == ref[k]
            else:
                assert rosbag.decode_odometry_ros1(raw) == rosbag.decode_odometry_msg(msg)
            n += 1
            if limit and n >= limit:
                break
    assert n > 0


def test_format_detected_by_content_under_any_name(tmp_path, shared_data):
    from rsm_graph.io.scans import detect_format

    ros1 = tmp_path / "recording.dat"
    ros1.symlink_to(shared_data / "radish/mit-csail/mit-csail.orig.bag")
    assert detect_format(ros1) == "rosbag1" and len(list(read_scans(ros1))) == 1988
    bag = write_ros2_bag(tmp_path / "b", mcap=True)
    renamed = tmp_path / "data.bin"
    renamed.write_bytes(next(bag.glob("*.mcap")).read_bytes())
    assert detect_format(renamed) == "mcap" and len(list(read_scans(renamed))) == 3
    assert detect_format(tmp_path / "b") == "rosbag2"
    text = tmp_path / "scans.dat"
    text.write_text("# carmen\nFLASER 3 1 1 1 0 0 0 0 0 0 1.0 h 1.0\n")
    assert detect_format(text) == "carmen" and len(list(read_scans(text))) == 1


def test_odometry_going_back_is_an_error_naming_the_message(tmp_path):
    bag = write_ros2_bag(tmp_path / "b", odom_stamps=(1.0, 1.1, 1.2, 1.15, 1.3, 1.4, 1.5))
    with pytest.raises(InputError, match=r"\(message \d+\): odometry stamp 1.15 on /odom is before"):
        list(read_scans(bag))
    r = read_scans(bag, skip_bad=True)
    assert len(list(r)) == 3 and r.stats.skipped == 1


def test_non_finite_odometry_or_beam_geometry_is_an_error_naming_the_message(tmp_path):
    bag = write_ros2_bag(tmp_path / "b", odom_pose=lambda t: (float("nan") if t == 1.2 else t, 0.0, t))
    with pytest.raises(InputError, match=r"\(message \d+\): x on /odom is not a finite number"):
        list(read_scans(bag))
    r = read_scans(bag, skip_bad=True)
    scans = list(r)
    assert len(scans) == 3 and r.stats.skipped == 1 and all(s.odom is not None for s in scans)
    assert all(np.isfinite(s.odom_xyt()).all() for s in scans)
    bag = write_ros2_bag(tmp_path / "c", angle_increment=float("nan"))
    with pytest.raises(InputError, match=r"angle_increment on /scan is not a finite number"):
        list(read_scans(bag))


def test_reader_closes_early_as_context_manager(tmp_path):
    bag = write_ros2_bag(tmp_path / "b")
    with read_scans(bag) as r:
        first = next(r)
    assert first.stamp == pytest.approx(1.05)
    with pytest.raises(StopIteration):
        next(r)
