"""KITTI and CSV trajectories: round trips and bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rsm_graph.errors import InputError
from rsm_graph.io.csvio import read_csv, write_csv
from rsm_graph.io.kitti import kitti_row, read_kitti, write_kitti


def _traj(n=10):
    rng = np.random.default_rng(3)
    return (100.0 + np.arange(n) * 0.1,
            np.column_stack([rng.normal(0, 9, n), rng.normal(0, 9, n), rng.uniform(-math.pi, math.pi, n)]))


def test_kitti_row_is_R_t_row_major():
    m = np.array(kitti_row(1.0, 2.0, math.pi / 2)).reshape(3, 4)
    assert np.allclose(m[:, :3] @ [1.0, 0.0, 0.0] + m[:, 3], [1.0, 3.0, 0.0])


def test_kitti_round_trip_and_stamps(tmp_path):
    stamps, poses = _traj()
    write_kitti(tmp_path / "k.txt", poses, stamps=stamps, stamps_path=tmp_path / "times.txt")
    back = read_kitti(tmp_path / "k.txt")
    assert np.allclose(back, poses, atol=1e-12)
    assert np.array_equal(np.loadtxt(tmp_path / "times.txt"), stamps)


def test_kitti_errors(tmp_path):
    (tmp_path / "a.txt").write_text("1 0 0 0 0 1 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"a.txt:1: expected 12 fields"):
        read_kitti(tmp_path / "a.txt")
    (tmp_path / "b.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0.5\n")
    with pytest.raises(InputError, match=r"b.txt:1: pose is not planar"):
        read_kitti(tmp_path / "b.txt")


def test_csv_round_trip_with_extra_columns(tmp_path):
    stamps, poses = _traj()
    write_csv(tmp_path / "t.csv", stamps, poses, extra={"keyframe": np.arange(10) % 2})
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == "stamp,x,y,theta,keyframe"
    s, p = read_csv(tmp_path / "t.csv")
    assert np.array_equal(s, stamps) and np.array_equal(p, poses)


def test_csv_errors(tmp_path):
    (tmp_path / "a.csv").write_text("stamp,x,y\n1,2,3\n")
    with pytest.raises(InputError, match=r"a.csv:1: header lacks column\(s\) theta"):
        read_csv(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("stamp,x,y,theta\n1,2,3,4\n1,2,x,4\n")
    with pytest.raises(InputError, match=r"b.csv:3: field 3 \('x'\)"):
        read_csv(tmp_path / "b.csv")
    with pytest.raises(ValueError, match="column 'k' has 2 values"):
        write_csv(tmp_path / "c.csv", [1.0], [[0, 0, 0]], extra={"k": [1, 2]})
    assert not (tmp_path / "c.csv").exists()
