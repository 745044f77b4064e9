"""Nothing lost, ever: output folders never delete what rsm-graph did not write, every check happens before
the work, non-finite input stops at its file and line, messages say what is true, and only the project's
own errors are dressed as one-line user errors. Each test first builds the case a user ran into."""
from __future__ import annotations

import gzip
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rsm_graph.atomic import OUTPUT_MARKER
from rsm_graph.cli import main

RUN_OUTPUTS = {"trajectory.tum", "keyframes.tum", "keyframes_covariance.txt", "graph.g2o", "map.pgm", "map.yaml",
               "trajectory.png", "report.json", "report.html"}


@pytest.fixture(scope="module")
def small(repo_root, tmp_path_factory):
    """The first 60 scans of the demo log as a plain CARMEN file, and one `run` of it (runs/r1)."""
    base = tmp_path_factory.mktemp("small")
    with gzip.open(repo_root / "data" / "demo.clf.gz", "rt") as fh:
        lines = [next(fh) for _ in range(66)]
    log = base / "small.clf"
    log.write_text("".join(lines))
    assert main(["run", str(log), "--out", str(base / "runs" / "r1"), "--no-progress"]) == 0
    return log, base / "runs" / "r1"


@pytest.fixture()
def run_folder(small, tmp_path):
    """A private copy of the run folder (its marker included)."""
    out = tmp_path / "runs" / "r2"
    shutil.copytree(small[1], out)
    return out


@pytest.fixture()
def no_pipeline(monkeypatch):
    """Fail the test if the pipeline starts: the error under test must come before any work."""
    def started(*a, **k):
        raise AssertionError("the pipeline started before the error was found")

    monkeypatch.setattr("rsm_graph.pipeline.run_scans", started)


def _laser_lines(log: Path) -> tuple[list[str], list[int]]:
    lines = log.read_text().splitlines(keepends=True)
    return lines, [i for i, line in enumerate(lines) if line.startswith("ROBOTLASER1")]


def _edited(log: Path, out: Path, scan: int, field: int, value: str) -> tuple[Path, int]:
    """A copy of ``log`` with token ``field`` of its ``scan``-th laser line set to ``value`` → (path, line)."""
    lines, idx = _laser_lines(log)
    tokens = lines[idx[scan]].split()
    tokens[field] = value
    lines[idx[scan]] = " ".join(tokens) + "\n"
    out.write_text("".join(lines))
    return out, idx[scan] + 1


def _one_line(capsys, *needles) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def _odometry_x_field(log: Path) -> int:
    """Token index of the odometry x of a ROBOTLASER1 line (after ranges, remissions and the laser pose)."""
    _lines, idx = _laser_lines(log)
    t = log.read_text().splitlines()[idx[0]].split()
    n = int(t[8])
    return 10 + n + int(t[9 + n]) + 3


# ---- 1. output folders ---------------------------------------------------------------------------------

def test_run_refuses_an_output_folder_holding_its_input(small, run_folder, capsys, no_pipeline):
    log = run_folder / "mylog.clf"  # the user keeps the log inside an earlier output folder
    shutil.copy(small[0], log)
    before = sorted(p.name for p in run_folder.iterdir())
    assert main(["run", str(log), "--out", str(run_folder), "--no-progress"]) == 2
    _one_line(capsys, "holds the input", "mylog.clf")
    assert log.read_text() == small[0].read_text()
    assert sorted(p.name for p in run_folder.iterdir()) == before


def test_map_out_onto_the_run_folder_keeps_the_run(small, run_folder, tmp_path, capsys):
    log = small[0]
    before = {p.name: p.read_bytes() for p in run_folder.iterdir()}
    assert main(["map", str(log), str(run_folder / "trajectory.tum"), "--out", str(run_folder)]) == 2
    _one_line(capsys, "holds the input", "trajectory.tum")
    # with the trajectory elsewhere the run folder is still another command's outputs
    traj = tmp_path / "t.tum"
    shutil.copy(run_folder / "trajectory.tum", traj)
    assert main(["map", str(log), str(traj), "--out", str(run_folder)]) == 2
    _one_line(capsys, "outputs of `rsm-graph run`")
    assert {p.name: p.read_bytes() for p in run_folder.iterdir()} == before
    assert main(["map", str(log), str(traj), "--out", str(tmp_path / "map")]) == 0  # a folder of its own


def test_files_a_user_adds_to_an_output_folder_survive_the_next_run(small, run_folder, capsys, no_pipeline):
    (run_folder / "notes.txt").write_text("my notes")
    assert main(["run", str(small[0]), "--out", str(run_folder), "--no-progress"]) == 2
    _one_line(capsys, "'notes.txt'", "did not write")
    assert (run_folder / "notes.txt").read_text() == "my notes"
    assert RUN_OUTPUTS <= {p.name for p in run_folder.iterdir()}


def test_a_run_replaces_its_own_earlier_output(small, run_folder, capsys):
    assert main(["run", str(small[0]), "--out", str(run_folder), "--no-progress"]) == 0
    assert {p.name for p in run_folder.iterdir()} == RUN_OUTPUTS | {OUTPUT_MARKER}
    assert not [p for p in run_folder.parent.iterdir() if p.name.startswith(".")]


# ---- 2. fail early, or not at all ------------------------------------------------------------------------

def test_out_under_a_file_fails_before_the_pipeline(small, tmp_path, capsys, no_pipeline):
    (tmp_path / "somefile").write_text("x")
    assert main(["run", str(small[0]), "--out", str(tmp_path / "somefile" / "x"), "--no-progress"]) == 2
    _one_line(capsys, "somefile", "is a file")


@pytest.mark.parametrize("argv", [
    ["simulate", "warehouse", "--out", "{bad}"],
    ["calibrate", "{log}", "--out", "{bad}/s.yaml"],
    ["info", "{log}", "--json", "{bad}/i.json"],
    ["eval", "{traj}", "--reference", "{traj}", "--json", "{bad}/e.json"],
    ["map", "{log}", "{traj}", "--out", "{bad}"],
    ["demo", "--out", "{bad}"],
])
def test_every_command_checks_its_output_location_first(small, tmp_path, capsys, argv):
    (tmp_path / "somefile").write_text("x")
    bad = tmp_path / "somefile" / "x"
    values = dict(bad=bad, log=small[0], traj=small[1] / "trajectory.tum")
    assert main([a.format(**values) for a in argv]) == 2
    _one_line(capsys, "somefile", "is a file")


@pytest.mark.parametrize("yaml_text, key", [("keyframes:\n  distance: .nan\n", "keyframes.distance"),
                                            ("preprocess:\n  voxel: .inf\n", "preprocess.voxel")])
def test_non_finite_config_values_fail_before_the_pipeline(small, tmp_path, capsys, no_pipeline, yaml_text, key):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml_text)
    assert main(["run", str(small[0]), "--config", str(cfg), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    _one_line(capsys, key, "finite")
    assert not (tmp_path / "o").exists()


def test_non_finite_option_values_fail_before_any_work(small, tmp_path, capsys, no_pipeline):
    assert main(["run", str(small[0]), "--range-max", "nan", "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys, "--range-max")
    assert main(["map", str(small[0]), str(small[1] / "trajectory.tum"), "--out", str(tmp_path / "m"),
                 "--resolution", "inf"]) == 2
    _one_line(capsys, "--resolution")


def test_nan_stamp_without_stamp_checks_names_its_line(small, tmp_path, capsys):
    log, line = _edited(small[0], tmp_path / "nan_stamp.clf", 5, -3, "nan")
    assert main(["run", str(log), "--no-check-stamps", "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    _one_line(capsys, f"nan_stamp.clf:{line}:", "timestamp", "not a finite number")
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_600_by_400_m_map_is_written_coarser_with_a_warning(small, tmp_path, capsys):
    """The 60 scans placed around a 600 m × 400 m rectangle: at 0.05 m that grid is ~100 M cells, which
    failed with 'exceeds'; now it is written at a coarser resolution and the run says so."""
    stamps = [float(line.split()[0]) for line in (small[1] / "trajectory.tum").read_text().splitlines()
              if not line.startswith("#")]
    perimeter = 2 * (600 + 400)
    rows = []
    for i, t in enumerate(stamps):
        s = perimeter * i / len(stamps)
        x, y, th = ((s, 0, 0) if s < 600 else (600, s - 600, math.pi / 2) if s < 1000 else
                    (1600 - s, 400, math.pi) if s < 1600 else (0, 2000 - s, -math.pi / 2))
        rows.append(f"{t!r} {x!r} {y!r} 0 0 0 {math.sin(th / 2)!r} {math.cos(th / 2)!r}\n")
    traj = tmp_path / "big.tum"
    traj.write_text("".join(rows))
    out = tmp_path / "map"
    assert main(["map", str(small[0]), str(traj), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "warning:" in captured.err and "coarsened to 0.15 m" in captured.err, captured.err
    meta = (out / "map.yaml").read_text()
    assert "resolution: 0.15" in meta
    w, h = map(int, re.search(r"map (\d+)x(\d+) cells at 0.15 m", captured.out).groups())
    assert 600 / 0.15 < w < 620 / 0.15 and 400 / 0.15 < h < 420 / 0.15


@pytest.mark.slow
def test_run_whose_map_would_not_fit_writes_it_coarser_and_says_so(small, tmp_path, capsys):
    """The run's own map (the case of the large building): at 2 mm the 30 m × 24 m map would be ~180 M
    cells, which stopped the run with 'build_grid: ... exceeds' after all the matching."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text("output:\n  map_resolution: 0.002\n  png: false\n")
    out = tmp_path / "o"
    assert main(["run", str(small[0]), "--config", str(cfg), "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "warning: the map's rays span" in err and "coarsened to" in err, err
    report = json.loads((out / "report.json").read_text())
    assert len(report["warnings"]) == 1 and "coarsened" in report["warnings"][0]
    assert report["missing_outputs"] == []
    assert {"map.pgm", "map.yaml", "trajectory.tum"} <= {p.name for p in out.iterdir()}


def test_an_optional_output_that_cannot_be_written_leaves_the_rest(small, tmp_path, capsys, monkeypatch):
    def disk_full(path, *a, **k):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr("rsm_graph.io.plot.plot_trajectory_png", disk_full)
    out = tmp_path / "o"
    assert main(["run", str(small[0]), "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "warning: trajectory.png not written" in err and "No space left" in err
    assert {p.name for p in out.iterdir()} == RUN_OUTPUTS - {"trajectory.png"} | {OUTPUT_MARKER}
    report = json.loads((out / "report.json").read_text())
    assert [m["file"] for m in report["missing_outputs"]] == ["trajectory.png"]


# ---- 3. non-finite input -----------------------------------------------------------------------------

def test_nan_odometry_is_an_error_with_its_line_or_skipped_and_counted(small, tmp_path, capsys):
    log, line = _edited(small[0], tmp_path / "nan_odom.clf", 5, _odometry_x_field(small[0]), "nan")
    assert main(["info", str(log)]) == 2
    _one_line(capsys, f"nan_odom.clf:{line}:", "odometry x", "not a finite number")
    assert main(["run", str(log), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    _one_line(capsys, f"nan_odom.clf:{line}:")
    summary = tmp_path / "info.json"
    assert main(["info", str(log), "--skip-bad", "--json", str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["skipped_malformed"] == 1 and s["scans"] == s["scans_with_odometry"] == 59
    assert main(["run", str(log), "--skip-bad", "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["skipped_malformed"] == 1 and report["scans"] == 59
    assert f"nan_odom.clf:{line}:" in report["skipped_examples"][0]


@pytest.mark.parametrize("field, value, name", [(4, "nan", "angular resolution"), (2, "inf", "start angle"),
                                                (3, "-inf", "field of view")])
def test_non_finite_robotlaser_angles_name_the_field(small, tmp_path, capsys, field, value, name):
    log, line = _edited(small[0], tmp_path / "angles.clf", 3, field, value)
    assert main(["info", str(log)]) == 2
    _one_line(capsys, f"angles.clf:{line}:", name, "not a finite number")


def test_eval_refuses_non_finite_poses_and_writes_valid_json(small, tmp_path, capsys):
    traj = small[1] / "trajectory.tum"
    lines = traj.read_text().splitlines(keepends=True)
    tokens = lines[3].split()
    tokens[1] = "NaN"
    lines[3] = " ".join(tokens) + "\n"
    bad = tmp_path / "nan.tum"
    bad.write_text("".join(lines))
    out = tmp_path / "e.json"
    assert main(["eval", str(bad), "--reference", str(traj), "--json", str(out)]) == 2
    _one_line(capsys, "nan.tum:4:", "not a finite number")
    assert not out.exists()
    assert main(["eval", str(traj), "--reference", str(traj), "--json", str(out)]) == 0

    def no_constants(name):
        raise AssertionError(f"{name} in JSON")

    json.loads(out.read_text(), parse_constant=no_constants)


# ---- 4. messages that say what is true ---------------------------------------------------------------

def test_duplicate_stamp_advice_works_with_run(small, tmp_path, capsys):
    lines, idx = _laser_lines(small[0])
    stamp = lines[idx[4]].split()[-3]
    log, line = _edited(small[0], tmp_path / "dup.clf", 5, -3, stamp)
    assert main(["run", str(log), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    _one_line(capsys, f"dup.clf:{line}:", "--no-check-stamps")
    assert main(["run", str(log), "--no-check-stamps", "--out", str(tmp_path / "o"), "--no-progress"]) == 0


def test_stationary_scans_are_reported_as_usable_but_not_moving(small, tmp_path, capsys):
    lines, idx = _laser_lines(small[0])
    first = lines[idx[0]].split()
    still = []
    for i in range(40):
        t = first[:]
        t[-3] = t[-1] = repr(1000.0 + 0.1 * i)
        still.append(" ".join(t) + "\n")
    log = tmp_path / "still.clf"
    log.write_text("".join(still))
    assert main(["run", str(log), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    _one_line(capsys, "40 scans, 40 with at least 20 usable points", "only 1 keyframe", "hardly moves")


def test_a_beam_count_that_does_not_match_the_readings_is_named(tmp_path, capsys):
    log = tmp_path / "short_line.clf"  # 361 announced, 360 given
    log.write_text("FLASER 361 " + "1.0 " * 360 + "0 0 0 0 0 0 1.0 host 1.0\n")
    assert main(["info", str(log)]) == 2
    _one_line(capsys, "short_line.clf:1:", "beam count", "does not match the readings")


def test_map_without_matching_stamps_prints_plain_numbers(small, tmp_path, capsys):
    rows = [line for line in (small[1] / "trajectory.tum").read_text().splitlines() if not line.startswith("#")]
    shifted = tmp_path / "shifted.tum"
    shifted.write_text("".join(" ".join([repr(float(r.split()[0]) + 1e6)] + r.split()[1:]) + "\n" for r in rows))
    assert main(["map", str(small[0]), str(shifted), "--out", str(tmp_path / "m")]) != 0
    err = _one_line(capsys, "no scan of", "trajectory stamps 1001000.000")
    assert "np." not in err


def test_run_takes_the_log_options_of_the_other_commands():
    from rsm_graph.cli import build_parser

    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and isinstance(a.choices, dict))

    def options(name):
        return {s for a in sub.choices[name]._actions for s in a.option_strings}

    assert options("info") - {"--json"} <= options("run")


# ---- 5. leftovers, clashes, and what counts as a user error -------------------------------------------

_KILLED = """
import os, signal, sys
from rsm_graph.atomic import atomic_directory
with atomic_directory(sys.argv[1], "run") as d:
    (d / "trajectory.tum").write_text("half")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_sigkill_leftovers_are_cleaned_by_the_next_run(small, tmp_path, capsys):
    out = tmp_path / "o"
    subprocess.run([sys.executable, "-c", _KILLED, str(out)], timeout=120)
    left = [p.name for p in tmp_path.iterdir() if p.name.startswith(".o.")]
    assert len(left) == 1 and left[0].endswith(".tmp")
    other = tmp_path / ".o.not-ours.tmp"  # a look-alike without our marker stays
    other.mkdir()
    assert main(["run", str(small[0]), "--out", str(out), "--no-progress"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [".o.not-ours.tmp", "o"]


def test_compare_kernels_refuses_one_file_for_json_and_plot(tmp_path, capsys):
    graph = tmp_path / "g.g2o"
    graph.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    same = tmp_path / "x"
    assert main(["compare-kernels", str(graph), "--kernels", "none", "--json", str(same), "--plot", str(same)]) == 2
    _one_line(capsys, "--json", "--plot")
    assert not same.exists()


def test_an_internal_value_error_is_shown_as_a_bug(small, tmp_path, capsys, monkeypatch):
    def broken(*a, **k):
        raise ValueError("an internal inconsistency")

    monkeypatch.setattr("rsm_graph.io.tum.read_tum", broken)
    assert main(["eval", str(small[1] / "trajectory.tum"), "--reference", str(small[1] / "trajectory.tum")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "internal error" in err and "an internal inconsistency" in err


def test_sweep_without_dask_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    sweep = tmp_path / "s.yaml"
    sweep.write_text("graphs: []\n")
    assert main(["sweep", str(sweep)]) == 2
    _one_line(capsys, "pip install 'rsm-graph[sweep]'")


def test_demo_data_and_default_config_are_package_data():
    from rsm_graph.commands import demo

    assert demo.DEFAULT_CONFIG.is_file() and (demo.DATA / "demo.clf.gz").is_file()
    assert os.path.samefile(demo.DATA.parent, Path(demo.__file__).resolve().parents[1])
