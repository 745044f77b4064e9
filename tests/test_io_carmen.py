"""CARMEN reader/writer on hand-written lines: every message type, offsets, counts, and bad input."""
from __future__ import annotations

import gzip
import hashlib
import math

import numpy as np
import pytest

from rsm_graph import read_scans
from rsm_graph.errors import InputError
from rsm_graph.io.carmen import write_carmen
from rsm_graph.io.scan import make_scan
from rsm_graph.se2 import from_pose2


def _log(tmp_path, text, name="t.clf", gz=False):
    p = tmp_path / (name + (".gz" if gz else ""))
    if gz:
        p.write_bytes(gzip.compress(text.encode()))
    else:
        p.write_text(text)
    return p


def _flaser(ranges, laser, odom, t):
    return (f"FLASER {len(ranges)} {' '.join(map(str, ranges))} {' '.join(map(str, laser))} "
            f"{' '.join(map(str, odom))} {t} host {t + 0.001}\n")


def test_flaser_fields_geometry_and_validity(tmp_path):
    text = ("# a comment\nPARAM robot_frontlaser_offset 0.25 0 host 0\nPARAM robot_front_laser_max 20 0 host 0\n"
            + _flaser([1.0, 0.0, 2.0, 20.0, 81.91], (1, 2, 0.5), (1.1, 2.1, 0.4), 100.5)
            + "NEFF 30\n"
            + _flaser([3.0, 3.0, 3.0, 3.0, 3.0], (0, 0, 0), (0, 0, 0), 101.0))
    r = read_scans(_log(tmp_path, text))
    s1, s2 = list(r)
    assert s1.stamp == 100.5 and s1.index == 4
    assert np.array_equal(s1.ranges, [1.0, 0.0, 2.0, 20.0, 81.91])
    # zero, at-max and beyond-max readings are "no return"
    assert s1.valid.tolist() == [True, False, True, False, False]
    # 180° from -90° with spacing 180°/(n-1)
    assert np.allclose(s1.angles, np.radians([-90, -45, 0, 45, 90]))
    assert np.allclose(from_pose2(s1.odom), [1.1, 2.1, 0.4])
    assert np.allclose(from_pose2(s1.log_pose), [1, 2, 0.5])
    assert np.allclose(from_pose2(s1.laser_offset), [0.25, 0, 0])
    assert s1.range_max == 20.0
    assert np.allclose(s1.points(), [[0, -1.0], [2.0, 0]], atol=1e-12)
    assert r.stats.messages["NEFF"] == 1 and r.stats.scan_topic == "FLASER"
    assert len(read_scans(_log(tmp_path, text))) == 2


def test_flaser_without_param_uses_50m_and_spacing_override(tmp_path):
    text = _flaser([1.0] * 180, (0, 0, 0), (0, 0, 0), 1.0) + _flaser([50.0] * 180, (0, 0, 0), (0, 0, 0), 2.0)
    s1, s2 = list(read_scans(_log(tmp_path, text)))
    assert s1.range_max == 50.0 and not s2.valid.any()
    assert s1.angles[1] - s1.angles[0] == pytest.approx(math.pi / 179)
    t1, _ = list(read_scans(_log(tmp_path, text), beam_spacing_deg=1.0))
    assert t1.angles[0] == pytest.approx(-math.pi / 2) and t1.angles[-1] == pytest.approx(math.radians(89))


def test_rlaser_faces_backwards_and_topic_choice(tmp_path):
    text = (_flaser([1.0, 1.0, 1.0], (0, 0, 0), (0, 0, 0), 1.0)
            + _flaser([2.0, 2.0, 2.0], (0, 0, 0), (0, 0, 0), 1.5).replace("FLASER", "RLASER")
            + "PARAM robot_rearlaser_offset -0.3 0 h 0\n"
            + _flaser([2.0, 2.0, 2.0], (0, 0, 0), (0, 0, 0), 2.5).replace("FLASER", "RLASER"))
    front = list(read_scans(_log(tmp_path, text)))
    assert [s.stamp for s in front] == [1.0]
    rear = list(read_scans(_log(tmp_path, text), scan_topic="RLASER"))
    assert [s.stamp for s in rear] == [1.5, 2.5]
    assert np.allclose(from_pose2(rear[0].laser_offset), [0, 0, math.pi])
    # PARAM lines apply to the scans after them
    assert np.allclose(from_pose2(rear[1].laser_offset), [-0.3, 0, math.pi])


def test_robotlaser1_geometry_remissions_and_offset(tmp_path):
    laser, robot = (2.0, 1.0, 0.5), (1.9, 1.0, 0.5)
    line = ("ROBOTLASER1 0 -1.0 2.0 0.5 30.0 0.01 0 5 1 2 3 30 4 5 10 20 30 40 50 "
            f"{' '.join(map(str, laser))} {' '.join(map(str, robot))} 0.1 0 0.5 0.5 0.1 55.25 host 55.3\n")
    (s,) = list(read_scans(_log(tmp_path, line)))
    assert np.allclose(s.angles, [-1.0, -0.5, 0.0, 0.5, 1.0])
    assert s.range_max == 30.0 and s.valid.tolist() == [True, True, True, False, True]
    assert np.array_equal(s.intensities, [10, 20, 30, 40, 50])
    assert s.stamp == 55.25
    off = from_pose2(s.laser_offset)
    # robot ∘ offset must give back the laser pose
    from rsm_graph.se2 import compose
    assert np.allclose(compose(np.array(robot), off), laser)


def test_rawlaser_gets_odom_lines_interpolated(tmp_path):
    text = ("ODOM 0 0 0 0 0 0 10.0 h 10.0\n"
            "RAWLASER1 0 -1.5 3.0 1.5 8.0 0.01 0 3 1 2 3 0 10.5 h 10.5\n"
            "ODOM 2 0 1.0 0 0 0 11.0 h 11.0\n"
            "RAWLASER1 0 -1.5 3.0 1.5 8.0 0.01 0 3 1 2 3 0 11.5 h 11.5\n")
    s1, s2 = list(read_scans(_log(tmp_path, text)))
    from rsm_graph.se2 import interpolate
    assert np.allclose(from_pose2(s1.odom), interpolate(np.zeros(3), np.array([2, 0, 1.0]), 0.5))
    # after the last ODOM line: the last pose (documented zero-velocity extrapolation)
    assert np.allclose(from_pose2(s2.odom), [2, 0, 1.0])


def test_robotlaser_preferred_over_rawlaser_of_the_same_laser(tmp_path):
    raw = "RAWLASER1 0 -1.5 3.0 1.5 8.0 0.01 0 3 1 2 3 0 10.5 h 10.5\n"
    rob = "ROBOTLASER1 0 -1.5 3.0 1.5 8.0 0.01 0 3 1 2 3 0 0 0 0 0 0 0 0 0 0 0 0 10.5 h 10.5\n"
    r = read_scans(_log(tmp_path, raw + rob))
    assert len(list(r)) == 1 and r.stats.scan_topic == "ROBOTLASER1"


@pytest.mark.parametrize("line, needle", [
    ("FLASER 3 1 2\n", "need at least"),
    ("FLASER 3 1 2 x 0 0 0 0 0 0 5 h 5\n", "field 3 ('x')"),
    ("FLASER 3 1 2 3 0 0 0 0 0 0\n", "ends before the timestamp"),
    ("FLASER 3 1 2 3 0 0 0 0 0 0 5 h 5 7 8\n", "counts in the line do not match"),
    ("FLASER x 1 2 3\n", "is not an integer"),
    ("ROBOTLASER1 0 -1 2 1 8 0.01 0 3 1 2 3 2 5\n", "need at least"),
])
def test_malformed_lines(tmp_path, line, needle):
    good = (_flaser([1, 1, 1], (0, 0, 0), (0, 0, 0), 1.0) if line.startswith("FLASER") else
            "ROBOTLASER1 0 -1 2 1 8 0.01 0 3 1 2 3 0 0 0 0 0 0 0 0 0 0 0 0 1.0 h 1.0\n")
    p = _log(tmp_path, good + line)
    with pytest.raises(InputError) as exc:
        list(read_scans(p))
    msg = str(exc.value)
    assert msg.startswith(f"{p}:2: ") and needle in msg and "\n" not in msg
    r = read_scans(p, skip_bad=True)
    assert len(list(r)) == 1 and r.stats.skipped == 1


def test_duplicate_and_backward_stamps(tmp_path):
    a = _flaser([1, 1, 1], (0, 0, 0), (0, 0, 0), 5.0)
    p = _log(tmp_path, a + a.replace(" 5.0 host", " 4.0 host") + a)
    with pytest.raises(InputError, match=r":2: scan stamp 4.0 is before the previous scan's \(5.0\)"):
        list(read_scans(p))
    p2 = _log(tmp_path, a + a, name="dup.clf")
    with pytest.raises(InputError, match=r"dup.clf:2: scan stamp 5.0 is the same as"):
        list(read_scans(p2))
    r = read_scans(p, skip_bad=True)
    assert len(list(r)) == 1 and r.stats.skipped == 2
    assert len(list(read_scans(p, check_stamps=False))) == 3


def test_truncated_gzip_empty_and_missing(tmp_path):
    body = "".join(_flaser([1.0] * 50, (0, 0, 0), (0, 0, 0), float(i)) for i in range(1, 400))
    full = gzip.compress(body.encode())
    p = tmp_path / "cut.clf.gz"
    p.write_bytes(full[: len(full) // 2])
    with pytest.raises(InputError, match=r"cut.clf.gz:\d+: corrupt or truncated gzip"):
        list(read_scans(p))
    (tmp_path / "empty.clf").write_text("")
    with pytest.raises(InputError, match="empty file"):
        read_scans(tmp_path / "empty.clf")
    with pytest.raises(InputError, match="no such file"):
        read_scans(tmp_path / "missing.clf")
    (tmp_path / "nolaser.clf").write_text("ODOM 0 0 0 0 0 0 1 h 1\n")
    with pytest.raises(InputError, match="no laser scans"):
        list(read_scans(tmp_path / "nolaser.clf"))


def _scans(n=6, beams=9, fov=math.radians(270)):
    rng = np.random.default_rng(1)
    out = []
    for i in range(n):
        r = rng.uniform(0.5, 9.0, beams)
        r[2] = np.inf
        out.append(make_scan(100.0 + 0.1 * i, r, -fov / 2, fov / (beams - 1), 0.1, 10.0,
                             odom=(0.1 * i, 0.02 * i, 0.01 * i), laser_offset=(0.2, 0.0, 0.0)))
    return out


def test_write_carmen_robotlaser_round_trip_gz_deterministic(tmp_path):
    scans = _scans()
    p = tmp_path / "sim.clf.gz"
    write_carmen(p, scans, odometry=([99.95, 100.25], [[0, 0, 0], [1, 1, 1]]))
    first = hashlib.sha256(p.read_bytes()).hexdigest()
    write_carmen(p, scans, odometry=([99.95, 100.25], [[0, 0, 0], [1, 1, 1]]))
    assert hashlib.sha256(p.read_bytes()).hexdigest() == first
    back = list(read_scans(p))
    assert len(back) == len(scans)
    for a, b in zip(scans, back):
        assert b.stamp == a.stamp
        assert np.array_equal(a.valid, b.valid)
        assert np.allclose(a.ranges[a.valid], b.ranges[b.valid], atol=5e-5)
        assert np.allclose(a.angles, b.angles, atol=1e-12)
        assert np.allclose(from_pose2(a.odom), from_pose2(b.odom), atol=1e-12)
        assert np.allclose(from_pose2(b.laser_offset), [0.2, 0, 0], atol=1e-12)
        assert b.range_max == 10.0
    assert gzip.decompress(p.read_bytes()).decode().count("\nODOM ") == 2


def test_write_carmen_flaser_round_trip_and_geometry_check(tmp_path):
    scans = _scans(beams=181, fov=math.pi)
    p = tmp_path / "f.log"
    write_carmen(p, scans, fmt="FLASER")
    back = list(read_scans(p))
    assert back[0].range_max == 10.0  # via PARAM robot_front_laser_max
    for a, b in zip(scans, back):
        assert np.array_equal(a.valid, b.valid) and np.allclose(a.angles, b.angles, atol=1e-12)
        assert np.allclose(from_pose2(a.odom), from_pose2(b.odom), atol=1e-12)
    with pytest.raises(ValueError, match="ROBOTLASER1"):
        write_carmen(tmp_path / "g.log", _scans(), fmt="FLASER")
    assert not (tmp_path / "g.log").exists()


def test_laser_found_after_a_long_header(tmp_path):
    text = "".join(f"PARAM p{i} 1 0 h 0\n" for i in range(6000)) + _flaser([1, 1, 1], (0, 0, 0), (0, 0, 0), 1.0)
    assert len(list(read_scans(_log(tmp_path, text)))) == 1


def test_write_carmen_without_finite_max_range(tmp_path):
    r = [1.0, np.inf, np.nan, 2.0]
    for fmt, start, inc in (("ROBOTLASER1", -0.3, 0.2), ("FLASER", -math.pi / 2, math.pi / 3)):
        write_carmen(tmp_path / "a.clf", [make_scan(1.0, r, start, inc, 0.0, math.inf, odom=(0, 0, 0))], fmt=fmt)
        (b,) = list(read_scans(tmp_path / "a.clf"))
        assert b.valid.tolist() == [True, False, False, True] and b.range_max == math.inf
