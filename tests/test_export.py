"""`rsm-graph export`: a run's poses written for other tools and read back by our readers and by rosbags."""
import math
import shutil

import numpy as np
import pytest

from rsm_graph import cli, se2
from rsm_graph.io.carmen import read_carmen
from rsm_graph.io.csvio import read_csv
from rsm_graph.io.kitti import read_kitti
from rsm_graph.io.scans import read_scans
from rsm_graph.io.tum import read_tum


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    assert cli.main(["simulate", "corridor", "--seed", "1", "--duration", "20", "--out", str(d), "--name", "c"]) == 0
    log = d / "c.clf.gz"
    # the run's map of every return, so that the exported log, mapped with --keep-dynamic, must give it exactly
    # (the static map's labels are tested against neighbouring scans the corrected log no longer holds)
    (d / "all.yaml").write_text("dynamics:\n  static_map: false\n")
    assert cli.main(["run", str(log), "--out", str(d / "run"), "--no-progress", "--config", str(d / "all.yaml")]) == 0
    stamps, lasers = read_tum(d / "run" / "trajectory.tum")
    scans = list(read_scans(log))
    bases = np.array([se2.compose(p, se2.inverse(s.laser_offset)) for s, p in zip(scans, lasers)])
    return dict(dir=d, log=log, run=d / "run", stamps=stamps, lasers=lasers, bases=bases, scans=scans)


def _angle_diff(a, b):
    return np.abs(np.vectorize(se2.wrap_angle)(np.asarray(a) - np.asarray(b)))


def test_corrected_carmen_log_holds_the_estimate_and_gives_the_runs_map(run, tmp_path):
    out = tmp_path / "corrected.clf"
    assert cli.main(["export", str(run["run"]), str(out), "--to", "carmen"]) == 0
    kf_stamps, kf_poses = read_tum(run["run"] / "keyframes.tum")
    got = list(read_carmen(out))
    assert np.array_equal([s.stamp for s in got], kf_stamps)  # the keyframe scans, as classic corrected logs
    logged = np.array([s.log_pose for s in got])
    np.testing.assert_allclose(logged[:, :2], kf_poses[:, :2], atol=1e-9)
    assert _angle_diff(logged[:, 2], kf_poses[:, 2]).max() < 1e-9
    by_stamp = {s.stamp: s for s in run["scans"]}
    for s in got:  # the log's own scans, unchanged
        orig = by_stamp[s.stamp]
        assert np.array_equal(s.ranges, orig.ranges) and np.allclose(s.angles, orig.angles, atol=1e-12)
        np.testing.assert_allclose(s.laser_offset, orig.laser_offset, atol=1e-12)
    assert cli.main(["map", str(out), "--out", str(tmp_path / "map"), "--keep-dynamic"]) == 0
    assert (tmp_path / "map" / "map.pgm").read_bytes() == (run["run"] / "map.pgm").read_bytes()
    assert (tmp_path / "map" / "map.yaml").read_text() == (run["run"] / "map.yaml").read_text()


def _stamp(h):
    return h.stamp.sec + h.stamp.nanosec * 1e-9


@pytest.mark.parametrize("fmt", ["ros2", "mcap"])
def test_bag_read_back_by_rosbags_and_by_our_reader(run, tmp_path, fmt):
    from rosbags.highlevel import AnyReader

    out = tmp_path / "bag"
    assert cli.main(["export", str(run["run"]), str(out), "--to", fmt]) == 0
    n = len(run["stamps"])
    tf, path, static, scan_stamps = [], None, [], []
    with AnyReader([out]) as reader:
        assert {c.topic for c in reader.connections} == {"/scan", "/tf", "/tf_static", "/odom", "/path"}
        for c, _, raw in reader.messages():
            m = reader.deserialize(raw, c.msgtype)
            if c.topic == "/tf":
                (t,) = m.transforms
                assert (t.header.frame_id, t.child_frame_id) == ("map", "base_link")
                q = t.transform.rotation
                tf.append((_stamp(t.header), t.transform.translation.x, t.transform.translation.y,
                           2 * math.atan2(q.z, q.w)))
            elif c.topic == "/path":
                path = m
            elif c.topic == "/tf_static":
                static.extend(m.transforms)
            elif c.topic == "/scan":
                scan_stamps.append(_stamp(m.header))
    tf = np.array(tf)
    assert len(tf) == n == len(scan_stamps)
    np.testing.assert_allclose(tf[:, 0], run["stamps"], atol=1e-9)
    np.testing.assert_allclose(tf[:, 1:3], run["bases"][:, :2], atol=1e-9)
    assert _angle_diff(tf[:, 3], run["bases"][:, 2]).max() < 1e-9
    assert path.header.frame_id == "map" and len(path.poses) == n
    np.testing.assert_allclose([p.pose.position.x for p in path.poses], run["bases"][:, 0], atol=1e-9)
    assert [(s.header.frame_id, s.child_frame_id) for s in static] == [("base_link", "laser")]
    ours = list(read_scans(out))  # our reader: the same scans, odometry and laser offset
    np.testing.assert_allclose([s.stamp for s in ours], run["stamps"], atol=1e-9)
    for a, b in zip(ours, run["scans"]):
        np.testing.assert_allclose(a.ranges, b.ranges, rtol=1e-7, atol=1e-6)  # float32 in the message
        np.testing.assert_allclose(a.odom, b.odom, atol=1e-9)
        np.testing.assert_allclose(a.laser_offset, b.laser_offset, atol=1e-9)
        np.testing.assert_allclose(a.angles, b.angles, atol=1e-6)


def test_kitti_csv_and_tum_read_back(run, tmp_path):
    assert cli.main(["export", str(run["run"]), str(tmp_path / "k"), "--to", "kitti"]) == 0
    np.testing.assert_allclose(read_kitti(tmp_path / "k" / "poses.txt"), run["lasers"], atol=1e-12)
    times = np.loadtxt(tmp_path / "k" / "times.txt")
    assert np.array_equal(times, run["stamps"])
    assert cli.main(["export", str(run["run"]), str(tmp_path / "t.csv"), "--to", "csv", "--frame", "base"]) == 0
    t, p = read_csv(tmp_path / "t.csv")
    assert np.array_equal(t, run["stamps"])
    np.testing.assert_allclose(p, run["bases"], atol=1e-12)
    assert cli.main(["export", str(run["run"]), str(tmp_path / "t.tum"), "--to", "TUM", "--scans", "keyframes"]) == 0
    t, p = read_tum(tmp_path / "t.tum")
    kt, kp = read_tum(run["run"] / "keyframes.tum")
    assert np.array_equal(t, kt) and np.allclose(p, kp, atol=1e-12)


def _error(capsys, argv):
    code = cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert code != 0 and len(err.splitlines()) == 1, err
    return err


def test_bad_input_is_one_line_and_leaves_no_output(run, tmp_path, capsys):
    out = tmp_path / "x.csv"
    err = _error(capsys, ["export", str(tmp_path / "nothing"), str(out), "--to", "csv"])
    assert "no such run folder" in err
    err = _error(capsys, ["export", str(run["run"]), str(out), "--to", "pcd"])
    assert "unknown export format 'pcd'" in err and "carmen" in err
    err = _error(capsys, ["export", str(run["dir"]), str(out), "--to", "csv"])
    assert "no report.json" in err
    # the log moved: named, with the way out; --log gives its new place
    moved = tmp_path / "moved.clf.gz"
    run_copy = tmp_path / "run"
    shutil.copytree(run["run"], run_copy)
    shutil.copy(run["log"], moved)
    report = (run_copy / "report.json").read_text()
    (run_copy / "report.json").write_text(report.replace(str(run["log"]), str(tmp_path / "gone.clf.gz")))
    err = _error(capsys, ["export", str(run_copy), str(out), "--to", "csv"])
    assert "gone.clf.gz" in err and "--log" in err
    # another log in its place: its scans are not the run's
    other = tmp_path / "other"
    assert cli.main(["simulate", "corridor", "--seed", "2", "--duration", "8", "--out", str(other), "--name", "o"]) == 0
    capsys.readouterr()
    err = _error(capsys, ["export", str(run_copy), str(out), "--to", "csv", "--log", str(other / "o.clf.gz")])
    assert "not the" in err and "scans of the run" in err
    assert not out.exists()
    assert cli.main(["export", str(run_copy), str(out), "--to", "csv", "--log", str(moved)]) == 0
    assert np.array_equal(read_csv(out)[0], run["stamps"])
    err = _error(capsys, ["export", str(run["run"]), str(run["run"] / "x.csv"), "--to", "csv"])
    assert "inside the input folder" in err
