"""The readers on the real logs in ../shared/data (skipped when the data is absent)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rsm_graph import read_scans
from rsm_graph.errors import InputError
from rsm_graph.se2 import between, from_pose2

from plain_rosbags import scan_stamps_and_odometry

# FLASER lines per SLAM-corrected log (counted with awk), and the logs whose stamp fields carry no clock
# (printed as 1.13486e+09 / 0 for every line): those parse only with check_stamps=False.
CORRECTED = {
    "acapulco": (861, True), "aces": (440, True), "belgioioso": (395, False), "csail": (406, False),
    "edmonton": (340, True), "fhw": (488, True), "freiburg-079": (4791, True), "freiburg-101": (292, True),
    "freiburg-campus": (2008, False), "infinite-corridor": (1941, False), "orebro": (237, False),
    "seattle": (241, True),
}
RAW = {"aces/aces.orig.bag": (7374, 180), "fr079/fr079.orig.bag": (4934, 360),
       "mit-csail/mit-csail.orig.bag": (1988, 361), "mit-csail/mit-csail.clf.gz": (1988, 361)}


@pytest.mark.parametrize("name", sorted(CORRECTED))
def test_every_corrected_log_parses(shared_data, name):
    path = shared_data / "radish-corrected" / f"{name}-corrected.log.gz"
    n, clock_ok = CORRECTED[name]
    if not clock_ok:
        with pytest.raises(InputError, match="stamps must increase"):
            list(read_scans(path))
    scans = list(read_scans(path, check_stamps=clock_ok))
    assert len(scans) == n
    assert all(s.odom is not None and s.log_pose is not None for s in scans)
    assert all(s.valid.any() for s in scans)
    # corrected logs: the laser pose stored in the line is the (corrected) odometry pose
    assert max(np.abs(between(from_pose2(s.odom), from_pose2(s.log_pose))).max() for s in scans) < 1e-9


@pytest.mark.parametrize("rel", sorted(RAW))
def test_every_raw_log_parses(shared_data, rel):
    n, beams = RAW[rel]
    r = read_scans(shared_data / "radish" / rel)
    scans = list(r)
    assert len(scans) == n == len(r)
    assert {s.n_beams for s in scans} == {beams}
    assert all(s.odom is not None for s in scans)
    stamps = np.array([s.stamp for s in scans])
    assert np.all(np.diff(stamps) > 0)


def test_mit_csail_carmen_and_bag_agree(shared_data):
    d = shared_data / "radish/mit-csail"
    clf = list(read_scans(d / "mit-csail.clf.gz"))
    bag = list(read_scans(d / "mit-csail.orig.bag"))
    assert len(clf) == len(bag) == 1988
    for a, b in zip(clf, bag):
        assert abs(a.stamp - b.stamp) < 1e-3
        assert np.allclose(a.ranges, b.ranges, atol=1e-3, rtol=0)
        assert np.array_equal(a.valid, b.valid)
        assert np.allclose(a.angles, b.angles, atol=1e-6)
        assert np.abs(between(from_pose2(a.odom), from_pose2(b.odom))).max() < 1e-3
        assert np.abs(between(from_pose2(a.laser_offset), from_pose2(b.laser_offset))).max() < 1e-9


def _plain_rosbags_odometry(bag):
    """An independent reader: rosbags' deserializer, linear interpolation of x, y and unwrapped yaw."""
    st, ot, op = scan_stamps_and_odometry(bag)
    yaw = np.unwrap(op[:, 2])
    return st, np.column_stack([np.interp(st, ot, op[:, 0]), np.interp(st, ot, op[:, 1]), np.interp(st, ot, yaw)])


def _plain_relation_error(stamps, poses, relations_path):
    """Mean |translation| and |rotation| (deg) of relation⁻¹ ∘ estimate, written out longhand."""
    rows = [[float(v) for v in ln.split()] for ln in open(relations_path) if ln.strip() and not ln.startswith("#")]
    te, re = [], []
    for t1, t2, x, y, _z, _r, _p, yaw in rows:
        a, b = poses[np.argmin(np.abs(stamps - t1))], poses[np.argmin(np.abs(stamps - t2))]
        c, s = math.cos(a[2]), math.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        ex, ey = c * dx + s * dy - x, -s * dx + c * dy - y
        cr, sr = math.cos(yaw), math.sin(yaw)
        te.append(math.hypot(cr * ex + sr * ey, -sr * ex + cr * ey))
        re.append(abs(math.degrees(math.remainder(b[2] - a[2] - yaw, 2 * math.pi))))
    return float(np.mean(te)), float(np.mean(re))


@pytest.mark.slow
@pytest.mark.parametrize("name, expect_trans", [("aces", 0.549), ("fr079", 6.504), ("mit-csail", 1.681)])
def test_export_odometry_relation_metric_matches_independent_reader(shared_data, tmp_path, name, expect_trans):
    from rsm_graph.cli import main
    from rsm_graph.io.relations import read_relations
    from rsm_graph.io.tum import read_tum
    from rsm_graph.metrics import relation_error

    d = shared_data / "radish" / name
    out = tmp_path / "odom.tum"
    assert main(["export-odometry", str(d / f"{name}.orig.bag"), str(out)]) == 0
    stamps, poses = read_tum(out)
    ours = relation_error(stamps, poses, read_relations(d / f"{name}.relations"))
    assert ours.n_missing == 0
    ref_t, ref_r = _plain_relation_error(*_plain_rosbags_odometry(d / f"{name}.orig.bag"), d / f"{name}.relations")
    assert ours.trans_mean == pytest.approx(ref_t, abs=2e-4)
    assert ours.rot_mean_deg == pytest.approx(ref_r, abs=2e-3)
    assert ours.trans_mean == pytest.approx(expect_trans, abs=1e-3)  # the numbers in the README
