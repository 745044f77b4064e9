"""TUM trajectories: exact round trip, evo compatibility, and one-line errors for bad files."""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rsm_graph.errors import InputError
from rsm_graph.io.tum import read_tum, write_tum


def _traj(n=20, seed=0):
    rng = np.random.default_rng(seed)
    stamps = 1134864629.895181894 + np.cumsum(rng.uniform(0.05, 0.3, n))
    poses = np.column_stack([rng.normal(0, 50, n), rng.normal(0, 50, n), rng.uniform(-math.pi, math.pi, n)])
    return stamps, poses


def test_round_trip_is_bit_exact(tmp_path):
    stamps, poses = _traj()
    write_tum(tmp_path / "t.tum", stamps, poses)
    s2, p2 = read_tum(tmp_path / "t.tum")
    assert np.array_equal(s2, stamps)
    assert np.array_equal(p2[:, :2], poses[:, :2])
    # yaw comes back through the quaternion: exact to rounding
    assert np.max(np.abs(np.angle(np.exp(1j * (p2[:, 2] - poses[:, 2]))))) < 1e-12


def test_line_layout_is_t_x_y_z_qx_qy_qz_qw(tmp_path):
    write_tum(tmp_path / "t.tum", [10.5], [[1.0, 2.0, math.pi / 2]])
    line = [ln for ln in (tmp_path / "t.tum").read_text().splitlines() if not ln.startswith("#")][0]
    v = [float(x) for x in line.split()]
    assert v[:7] == [10.5, 1.0, 2.0, 0.0, 0.0, 0.0, pytest.approx(math.sin(math.pi / 4))]
    assert v[7] == pytest.approx(math.cos(math.pi / 4))


# evo installs its scripts beside the interpreter (a venv's bin/ need not be on PATH)
EVO_TRAJ = shutil.which("evo_traj", path=str(Path(sys.executable).parent)) or shutil.which("evo_traj")


@pytest.mark.skipif(EVO_TRAJ is None, reason="evo not installed (pip install rsm-graph[test])")
def test_evo_reads_the_file(tmp_path):
    stamps, poses = _traj(15)
    write_tum(tmp_path / "t.tum", stamps, poses)
    out = subprocess.run([EVO_TRAJ, "tum", str(tmp_path / "t.tum")], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert "15 poses" in out.stdout


@pytest.mark.parametrize("text, needle", [
    ("1 2 3 0 0 0 0\n", ":1: expected 8 fields"),
    ("# c\n1 2 3 0 0 0 abc 1\n", ":2: field 7 ('abc')"),
    ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", ":2: stamp 1.0 is not after"),
    ("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", ":2: stamp 1.0 is not after"),
    ("1 0 0 0 0 0 0 0\n", ":1: quaternion has zero length"),
    ("1 0 0 0 0.3 0 0 0.95\n", ":1: pose is not planar"),
    ("", "no poses"),
    ("# only a comment\n\n", "no poses"),
])
def test_bad_files_name_file_and_line(tmp_path, text, needle):
    p = tmp_path / "bad.tum"
    p.write_text(text)
    with pytest.raises(InputError) as exc:
        read_tum(p)
    msg = str(exc.value)
    assert str(p) in msg and needle in msg and "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_tum(tmp_path / "nope.tum")


def test_failed_write_keeps_old_file(tmp_path):
    p = tmp_path / "t.tum"
    write_tum(p, [1.0], [[0.0, 0.0, 0.0]])
    before = p.read_bytes()
    with pytest.raises(ValueError):
        write_tum(p, [1.0, 2.0], [[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["t.tum"]
