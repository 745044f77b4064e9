"""Cross-command review: bad input gives one line naming the file or option, a non-zero exit, no output
and untouched inputs; `--help` of every command reads well."""
from __future__ import annotations

import argparse
import hashlib
import re
from pathlib import Path

import pytest

from rsm_graph.cli import COMMANDS, build_parser, main


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def small_log(repo_root, tmp_path):
    """The first 40 scans of the demo log as a plain CARMEN file, and their odometry as TUM."""
    import gzip

    with gzip.open(repo_root / "data" / "demo.clf.gz", "rt") as fh:
        lines = [next(fh) for _ in range(46)]
    log = tmp_path / "small.clf"
    log.write_text("".join(lines))
    assert main(["export-odometry", str(log), str(tmp_path / "odo.tum")]) == 0
    return log, tmp_path / "odo.tum"


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def test_simulate_name_must_be_a_plain_stem(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "office", "--duration", "0.3", "--out", str(out), "--name", "../escaped"]) == 2
    _one_line_error(capsys, "--name '../escaped'", "plain file stem")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_simulate_out_that_is_a_file_is_refused_and_kept(tmp_path, capsys):
    target = tmp_path / "notes.txt"
    target.write_text("keep me\n")
    assert main(["simulate", "office", "--duration", "0.3", "--out", str(target)]) == 2
    _one_line_error(capsys, f"--out {target}", "not a folder")
    assert target.read_text() == "keep me\n" and sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("text, needle", [
    ("lidar:\n  beams: -3\n", "lidar.beams: -3 is below the minimum 2"),
    ("lidar:\n  beems: 10\n", "unknown config key lidar.beems"),
    ("lidar: [1\n", ":2: invalid YAML"),
])
def test_simulate_config_errors_name_the_file(tmp_path, capsys, text, needle):
    cfg = tmp_path / "sensor.yaml"
    cfg.write_text(text)
    assert main(["simulate", "office", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = _one_line_error(capsys, needle)
    assert err.split("error: ", 1)[1].startswith(f"{cfg}"), err  # the file first, exactly once
    assert err.count(str(cfg)) == 1 and not (tmp_path / "o").exists()


@pytest.mark.parametrize("kind, needle", [
    ("folder", "is a folder, expected a world file"),
    ("binary", "not a text file"),
    ("empty", "got an empty file"),
])
def test_simulate_bad_world_file_is_one_line(tmp_path, capsys, kind, needle):
    world = tmp_path / "w.yaml"
    if kind == "folder":
        world.mkdir()
    else:
        world.write_bytes(b"\xff\xfe\x00\x01" if kind == "binary" else b"")
    assert main(["simulate", str(world), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, f"{world}: ", needle)
    assert not (tmp_path / "o").exists()


def test_log_commands_leave_their_inputs_untouched(small_log, tmp_path, capsys):
    log, traj = small_log
    before = {p: (_digest(p), p.stat().st_mtime_ns) for p in (log, traj)}
    assert main(["info", str(log), "--json", str(tmp_path / "info.json")]) == 0
    assert main(["export-odometry", str(log), str(tmp_path / "o2.tum"), "--frame", "laser"]) == 0
    assert main(["map", str(log), str(traj), "--out", str(tmp_path / "map")]) == 0
    assert {p: (_digest(p), p.stat().st_mtime_ns) for p in (log, traj)} == before
    assert sorted(p.name for p in (tmp_path / "map").iterdir() if not p.name.startswith(".")) == [
        "map.pgm", "map.png", "map.yaml"]


def test_map_out_must_not_replace_a_folder_holding_the_inputs(small_log, capsys):
    log, traj = small_log
    assert main(["map", str(log), str(traj), "--out", str(log.parent)]) == 2
    _one_line_error(capsys, str(log.parent))
    assert log.exists() and traj.exists()


@pytest.mark.parametrize("argv", [
    ["export-odometry", "{log}", "{log}"],
    ["info", "{log}", "--json", "{log}"],
    ["map", "{log}", "{traj}", "--out", "{traj}"],
    ["map", "{log}", "{traj}", "--out", "{log}"],
])
def test_an_output_path_naming_an_input_is_refused(small_log, capsys, argv):
    log, traj = small_log
    before = {p: _digest(p) for p in (log, traj)}
    assert main([a.format(log=log, traj=traj) for a in argv]) == 2
    _one_line_error(capsys, "is an input of this command")
    assert {p: _digest(p) for p in (log, traj) if p.is_file()} == before


@pytest.mark.parametrize("where", ["folder", "under_a_file"])
def test_export_odometry_to_an_impossible_path_names_it(small_log, tmp_path, capsys, where):
    log, traj = small_log
    out = tmp_path if where == "folder" else traj / "o.tum"
    assert main(["export-odometry", str(log), str(out)]) == 2
    err = _one_line_error(capsys, str(out if where == "folder" else traj))
    assert ".tmp" not in err  # the user's path, not the temporary file's


def _subparsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_states_each_default_once(name):
    text = re.sub(r"\s+", " ", _subparsers()[name].format_help())
    doubled = re.findall(r"\(default: [^()]*\) \(default: [^()]*\)", text)
    assert not doubled, f"rsm-graph {name} --help: {doubled}"
    assert "Traceback" not in text and text.startswith(f"usage: rsm-graph {name}")


def test_progress_bar_final_line_leaves_no_tail_of_the_previous_one():
    import io

    from rsm_graph.progress import Progress

    stream = io.StringIO()
    bar = Progress(100, "x", stream=stream, enabled=True, min_interval=0.0)
    bar.update(50)
    bar.close()
    screen = ""
    for segment in stream.getvalue().split("\r")[1:]:  # what a terminal shows after each carriage return
        segment = segment.rstrip("\n")
        screen = segment + screen[len(segment):]
    assert screen.rstrip().endswith("done"), repr(screen)


def test_demo_refuses_a_foreign_out_folder_before_any_work(tmp_path, capsys):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me\n")
    assert main(["demo", "--out", str(foreign), "--no-progress"]) == 2
    _one_line_error(capsys, str(foreign), "not replacing it")
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_eval_and_compare_kernels_refuse_to_overwrite_their_inputs(tmp_path, capsys):
    traj = tmp_path / "t.tum"
    traj.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n")
    before = traj.read_text()
    assert main(["eval", str(traj), "--reference", str(traj), "--json", str(traj)]) == 2
    assert "is an input" in capsys.readouterr().err and traj.read_text() == before
    assert main(["eval", str(traj), "--reference", str(traj), "--delta", "0"]) == 2
    assert "--delta must be at least 1" in capsys.readouterr().err
    graph = tmp_path / "g.g2o"
    graph.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    g_before = graph.read_text()
    assert main(["compare-kernels", str(graph), "--kernels", "none", "--json", str(graph)]) == 2
    assert "is an input" in capsys.readouterr().err and graph.read_text() == g_before
