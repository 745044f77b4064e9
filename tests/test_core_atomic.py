"""Outputs appear whole or not at all."""
import os

import pytest

from rsm_graph.atomic import OUTPUT_MARKER, atomic_directory, atomic_write, write_text


def test_atomic_write_replaces_only_on_success(tmp_path):
    target = tmp_path / "out.txt"
    write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as fh:
            fh.write("new, half")
            raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.txt"]  # no temp file left behind
    write_text(target, "new")
    assert target.read_text() == "new"


def test_atomic_directory_swaps_in_whole_or_leaves_old(tmp_path):
    out = tmp_path / "run"
    with atomic_directory(out) as d:
        (d / "a.txt").write_text("1")
    assert (out / "a.txt").read_text() == "1"
    with pytest.raises(KeyboardInterrupt):
        with atomic_directory(out) as d:
            (d / "b.txt").write_text("partial")
            raise KeyboardInterrupt
    assert sorted(os.listdir(out)) == [OUTPUT_MARKER, "a.txt"]
    assert sorted(os.listdir(tmp_path)) == ["run"]
    with atomic_directory(out) as d:
        (d / "c.txt").write_text("2")
    assert sorted(os.listdir(out)) == [OUTPUT_MARKER, "c.txt"]
    assert sorted(os.listdir(tmp_path)) == ["run"]


def test_atomic_directory_never_replaces_what_it_did_not_write(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "log.clf").write_text("input")
    (tmp_path / "file.txt").write_text("input")
    for target in (tmp_path / "data", tmp_path / "file.txt"):
        with pytest.raises(OSError, match="not"):
            with atomic_directory(target) as d:
                (d / "a.txt").write_text("1")
    assert (tmp_path / "data" / "log.clf").read_text() == "input" and (tmp_path / "file.txt").read_text() == "input"
    assert sorted(os.listdir(tmp_path)) == ["data", "file.txt"]
    (tmp_path / "empty").mkdir()
    with atomic_directory(tmp_path / "empty") as d:
        (d / "a.txt").write_text("1")
    assert (tmp_path / "empty" / "a.txt").exists()


def test_outputs_get_ordinary_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "f.txt", "x")
        with atomic_directory(tmp_path / "d") as d:
            (d / "g.txt").write_text("y")
    finally:
        os.umask(old)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "d").stat().st_mode & 0o777 == 0o755
