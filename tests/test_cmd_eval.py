"""`rsm-graph eval`: printed numbers equal the library's, bad input is one line, JSON is written."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.cli import main
from rsm_graph.io.relations import read_relations
from rsm_graph.io.tum import write_tum
from rsm_graph.metrics import relation_error


@pytest.fixture()
def files(tmp_path):
    rng = np.random.default_rng(7)
    n = 30
    stamps = 10.0 + 0.5 * np.arange(n)
    truth = np.zeros((n, 3))
    for k in range(1, n):
        truth[k] = se2.compose(truth[k - 1], [0.4, 0.0, rng.normal(0, 0.2)])
    est = truth.copy()
    est[15:] = se2.compose(se2.compose(truth[14], [0.0, 0.1, 0.0]), se2.between(truth[14], truth[15:]))
    write_tum(tmp_path / "est.tum", stamps, est)
    write_tum(tmp_path / "ref.tum", stamps, se2.compose(np.array([5.0, -3.0, 1.0]), truth))
    lines = [f"{stamps[k]} {stamps[k + 1]} {r[0]} {r[1]} 0 0 0 {r[2]}"
             for k, r in enumerate(se2.between(truth[:-1], truth[1:]))]
    lines.append("99.0 100.0 1 0 0 0 0 0")  # stamps not in the trajectory: counted as missing
    (tmp_path / "gt.relations").write_text("# t1 t2 x y z roll pitch yaw\n" + "\n".join(lines) + "\n")
    return tmp_path


def test_eval_relations_prints_library_numbers(files, capsys):
    assert main(["eval", str(files / "est.tum"), "--relations", str(files / "gt.relations"),
                 "--json", str(files / "out.json")]) == 0
    out = capsys.readouterr().out
    from rsm_graph.io.tum import read_tum
    t, p = read_tum(files / "est.tum")
    r = relation_error(t, p, read_relations(files / "gt.relations"))
    assert r.n_used == 29 and r.n_missing == 1
    assert "29 used, 1 missing" in out
    assert f"{r.trans_mean:.4f} ± {r.trans_std:.4f} m" in out
    assert r.trans_mean == pytest.approx(0.1 / 29)  # one step is off by 0.1 m sideways
    data = json.loads((files / "out.json").read_text())
    assert data["relations"]["n_used"] == 29
    assert data["relations"]["trans_mean"] == pytest.approx(r.trans_mean)


def test_eval_reference_gives_ate_and_rpe(files, capsys):
    assert main(["eval", str(files / "est.tum"), "--reference", str(files / "ref.tum"),
                 "--json", str(files / "o.json")]) == 0
    out = capsys.readouterr().out
    assert "matched poses: 30 of 30" in out and "ATE (SE(2)-aligned)" in out and "RPE (delta 1)" in out
    d = json.loads((files / "o.json").read_text())
    assert 0 < d["ate"]["rmse"] < 0.1          # the reference is the truth moved rigidly: alignment undoes it
    assert d["rpe"]["trans_max"] == pytest.approx(0.1)
    main(["eval", str(files / "est.tum"), "--reference", str(files / "ref.tum"), "--no-align",
          "--json", str(files / "o2.json")])
    assert json.loads((files / "o2.json").read_text())["ate"]["rmse"] > 3.0


@pytest.mark.parametrize("extra, needle", [
    ([], "give --relations"),
    (["--relations", "MISSING"], "no such file"),
    (["--reference", "REF_BAD"], "expected 8 fields"),
])
def test_eval_errors_are_one_line(files, capsys, extra, needle):
    (files / "REF_BAD").write_text("1 2 3\n")
    extra = [str(files / e) if e in ("MISSING", "REF_BAD") else e for e in extra]
    assert main(["eval", str(files / "est.tum"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_eval_no_matching_relation_is_an_error(files, capsys):
    (files / "far.relations").write_text("500 501 1 0 0 0 0 0\n")
    assert main(["eval", str(files / "est.tum"), "--relations", str(files / "far.relations")]) == 2
    assert "none of the 1 relations" in capsys.readouterr().err


def test_entry_point_subprocess_no_traceback(files):
    exe = Path(sys.executable).with_name("rsm-graph")
    res = subprocess.run([str(exe), "eval", str(files / "est.tum"), "--relations", str(files / "nope")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1 and "no such file" in res.stderr
    ok = subprocess.run([str(exe), "eval", str(files / "est.tum"), "--relations", str(files / "gt.relations")],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and "29 used" in ok.stdout
