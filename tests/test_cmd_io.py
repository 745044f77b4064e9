"""`rsm-graph info`, `export-odometry` and `map`: outputs, one-line errors, nothing left on failure."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rsm_graph.cli import main
from rsm_graph.io.carmen import write_carmen
from rsm_graph.io.mapfile import read_map
from rsm_graph.io.scan import make_scan
from rsm_graph.io.tum import read_tum, write_tum
from rsm_graph.sim.geometry import box_segments, raycast


def _room_log(path, n=12, bad_line_after=None):
    """A CARMEN log of a robot driving through a 10 m × 6 m room (181 beams, FLASER)."""
    walls = box_segments(2.0, 1.0, 10.0, 6.0)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    scans, truth = [], []
    for i in range(n):
        pose = np.array([0.3 * i, 0.05 * i, 0.03 * i])
        r, _ = raycast(pose[:2], angles + pose[2], walls, None, 30.0)
        scans.append(make_scan(1000.0 + 0.2 * i, r, angles[0], angles[1] - angles[0], 0.0, 30.0, odom=pose))
        truth.append(pose)
    write_carmen(path, scans, fmt="FLASER")
    if bad_line_after is not None:
        lines = Path(path).read_text().splitlines(keepends=True)
        lines.insert(bad_line_after, "FLASER 181 1.0 2.0 oops\n")
        Path(path).write_text("".join(lines))
    return np.array([s.stamp for s in scans]), np.array(truth)


def test_export_odometry_writes_the_poses(tmp_path, capsys):
    stamps, truth = _room_log(tmp_path / "r.clf")
    assert main(["export-odometry", str(tmp_path / "r.clf"), str(tmp_path / "o.tum")]) == 0
    t, p = read_tum(tmp_path / "o.tum")
    assert np.array_equal(t, stamps) and np.allclose(p, truth, atol=1e-12)
    assert "wrote 12 odometry poses" in capsys.readouterr().out


def test_malformed_line_fails_cleanly_and_skip_bad_counts(tmp_path, capsys):
    _room_log(tmp_path / "r.clf", bad_line_after=8)
    out = tmp_path / "o.tum"
    assert main(["export-odometry", str(tmp_path / "r.clf"), str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{tmp_path / 'r.clf'}:9: FLASER" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["r.clf"]
    assert main(["export-odometry", str(tmp_path / "r.clf"), str(out), "--skip-bad"]) == 0
    cap = capsys.readouterr()
    assert "wrote 12 odometry poses" in cap.out and "skipped 1 malformed record" in cap.err


def test_info_summary_and_json(tmp_path, capsys):
    _room_log(tmp_path / "r.clf")
    assert main(["info", str(tmp_path / "r.clf"), "--json", str(tmp_path / "i.json")]) == 0
    text = capsys.readouterr().out
    assert "12 from FLASER" in text and "181" in text
    s = json.loads((tmp_path / "i.json").read_text())
    assert s["scans"] == 12 and s["beams"] == [181] and s["scans_with_odometry"] == 12
    assert s["duration_s"] == pytest.approx(2.2) and s["scan_rate_hz"] == pytest.approx(5.0)
    assert s["fov_deg_first_to_last_beam"] == [180.0] and s["range_max_m"] == [30.0]


def test_map_from_trajectory(tmp_path, capsys):
    stamps, truth = _room_log(tmp_path / "r.clf")
    write_tum(tmp_path / "t.tum", stamps[::2], truth[::2])  # poses for every other scan
    assert main(["map", str(tmp_path / "r.clf"), str(tmp_path / "t.tum"), "--out", str(tmp_path / "m"),
                 "--resolution", "0.1"]) == 0
    assert "from 6 of 12 scans" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "m").iterdir() if not p.name.startswith(".")) == [
        "map.pgm", "map.png", "map.yaml"]
    m = read_map(tmp_path / "m" / "map.yaml")
    occ = m.occupancy()
    assert (occ == 1).sum() > 100 and (occ == 0).sum() > 1000


def test_map_without_matching_stamps_leaves_nothing(tmp_path, capsys):
    stamps, truth = _room_log(tmp_path / "r.clf")
    write_tum(tmp_path / "t.tum", stamps + 50.0, truth)
    assert main(["map", str(tmp_path / "r.clf"), str(tmp_path / "t.tum"), "--out", str(tmp_path / "m")]) == 2
    assert "no scan of" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.clf", "t.tum"]


@pytest.mark.parametrize("name, content, needle", [
    ("missing.bag", None, "no such file"),
    ("e.clf", b"", "empty file"),
    ("x.dat", b"\x00\x01garbage", "unrecognised log format"),
])
def test_entry_point_errors_are_one_line(tmp_path, name, content, needle):
    exe = shutil.which("rsm-graph", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("rsm-graph entry point not installed")
    log = tmp_path / name
    if content is not None:
        log.write_bytes(content)
    for cmd in (["info", str(log)], ["export-odometry", str(log), str(tmp_path / "o.tum")]):
        r = subprocess.run([exe, *cmd], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2
        assert r.stderr.count("\n") == 1 and needle in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o.tum").exists()
