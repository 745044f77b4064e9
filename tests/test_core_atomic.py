"""Outputs appear whole or not at all, and never take anything with them that rsm-graph did not write."""
import json
import os
import signal
import subprocess
import sys

import pytest

from rsm_graph.atomic import (OUTPUT_MARKER, TEMP_MARKER, atomic_directory, atomic_write, check_replaceable,
                              json_text, write_json, write_text)
from rsm_graph.errors import OutputError, RsmError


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


def test_an_output_folder_lists_what_it_wrote_and_refuses_anything_else(tmp_path):
    out = tmp_path / "run"
    with atomic_directory(out, "run") as d:
        (d / "trajectory.tum").write_text("1")
    marker = json.loads((out / OUTPUT_MARKER).read_text())
    assert marker["command"] == "run" and marker["files"] == ["trajectory.tum"]
    # a file the user put there: refused before any work, with one line naming it, and kept
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="'notes.txt'.*did not write"):
        check_replaceable(out, "run")
    with pytest.raises(OutputError):
        with atomic_directory(out, "run") as d:
            raise AssertionError("not reached: refused before the body runs")
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    # another command's outputs are not this command's to replace
    with pytest.raises(OutputError, match="outputs of `rsm-graph run`"):
        check_replaceable(out, "map")
    assert isinstance(OutputError(out, "x"), RsmError) and isinstance(OutputError(out, "x"), OSError)


def test_a_folder_holding_an_input_is_refused(tmp_path):
    out = tmp_path / "r1"
    with atomic_directory(out, "run") as d:
        (d / "trajectory.tum").write_text("1")
    (out / "mylog.clf").write_text("input")
    with pytest.raises(OutputError, match="holds the input"):
        check_replaceable(out, "run", inputs=[out / "mylog.clf"])
    # an input that is one of the folder's own outputs is refused as well (it would be replaced)
    (out / "mylog.clf").unlink()
    with pytest.raises(OutputError, match="holds the input"):
        check_replaceable(out, "run", inputs=[out / "trajectory.tum"])
    bag = tmp_path / "bag"  # a ROS 2 bag is a folder: an output inside it would change the input
    bag.mkdir()
    with pytest.raises(OutputError, match="inside the input"):
        check_replaceable(bag / "out", "run", inputs=[bag])


def test_a_file_appearing_during_the_run_is_kept(tmp_path):
    out = tmp_path / "run"
    with atomic_directory(out, "run") as d:
        (d / "a.txt").write_text("1")
    with atomic_directory(out, "run") as d:
        (out / "added.txt").write_text("user")  # while the new outputs are being written
        (d / "a.txt").write_text("2")
    assert (out / "a.txt").read_text() == "2" and (out / "added.txt").read_text() == "user"


def test_output_location_under_a_file_fails_before_work(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        check_replaceable(tmp_path / "notes.txt" / "x", "run")
    with pytest.raises(OutputError, match="not a folder"):
        check_replaceable(tmp_path / "notes.txt", "run")


_KILLED_WRITER = """
import os, signal, sys
from rsm_graph.atomic import atomic_directory, atomic_write
out = sys.argv[1]
if sys.argv[2] == "swap":
    with atomic_directory(out, "run") as d:
        (d / "old.txt").write_text("previous")
with atomic_write(out + ".txt") as fh:
    fh.write("half")
    with atomic_directory(out, "run") as d:
        (d / "new.txt").write_text("half-written")
        os.kill(os.getpid(), signal.SIGKILL)
"""


def test_sigkill_leftovers_are_cleaned_by_the_next_write(tmp_path):
    out = tmp_path / "run"
    subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(out), "swap"], timeout=120)
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))
    assert len(left) == 2 and all(".rsm-" in n and n.endswith(".tmp") for n in left), left  # folder and file
    foreign = tmp_path / ".run.other.tmp"  # named alike but not ours (no marker): never touched
    foreign.mkdir()
    with atomic_directory(out, "run") as d:
        (d / "c.txt").write_text("2")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names[0] == ".run.other.tmp" and names[1].startswith(".run.txt.rsm-") and names[2:] == ["run"], names
    assert sorted(os.listdir(out)) == [OUTPUT_MARKER, "c.txt"]
    with atomic_write(tmp_path / "run.txt") as fh:  # the file's leftover goes at the next write of it
        fh.write("whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.other.tmp", "run", "run.txt"]


def test_a_kill_during_the_swap_puts_the_previous_folder_back(tmp_path):
    out = tmp_path / "run"
    with atomic_directory(out, "run") as d:
        (d / "old.txt").write_text("previous")
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(proc.stdout)  # a process id that no longer runs
    # the state a SIGKILL between the two renames leaves: the previous folder aside, the new one unswapped
    aside = tmp_path / f".run.rsm-{dead}-abc123.old"
    os.replace(out, aside)
    tmp = tmp_path / f".run.rsm-{dead}-def456.tmp"
    tmp.mkdir()
    (tmp / TEMP_MARKER).write_text(f"{dead}\n")
    check_replaceable(out, "run")
    assert sorted(os.listdir(tmp_path)) == ["run"]
    assert (out / "old.txt").read_text() == "previous"


def test_json_is_always_valid_json(tmp_path):
    import numpy as np

    text = json_text({"a": float("nan"), "b": [np.float64(1.5), np.inf], "c": np.int64(3)})
    assert json.loads(text) == {"a": None, "b": [1.5, None], "c": 3}
    write_json(tmp_path / "x.json", {"v": np.array([1.0, np.nan])})
    assert json.loads((tmp_path / "x.json").read_text()) == {"v": [1.0, None]}
