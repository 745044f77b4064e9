"""`rsm-graph compare-kernels` and ground-truth files: JSON as the issue specifies, honest numbers."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rsm_graph.cli import main
from rsm_graph.errors import InputError
from rsm_graph.io.g2o import write_g2o
from rsm_graph.io.tum import write_tum
from rsm_graph.study.ground_truth import read_ground_truth
from rsm_graph.study.synthetic import square_laps


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    graph, truth = square_laps(laps=3, side=10, seed=1)
    write_g2o(d / "g.g2o", graph)
    ids = sorted(truth)
    write_tum(d / "gt.tum", np.array(ids, dtype=float), np.array([truth[k] for k in ids]))
    return d


def test_json_plot_and_table(files, capsys):
    out, png = files / "r.json", files / "r.png"
    assert main(["compare-kernels", str(files / "g.g2o"), "--ground-truth", str(files / "gt.tum"),
                 "--mix", "random:30,local-group:10", "--group-size", "5", "--kernels", "none,dcs,screened",
                 "--seed", "2", "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "outlier-free L2" in text and "screened" in text
    data = json.loads(out.read_text())
    assert [k["kernel"] for k in data["kernels"]] == ["none", "dcs", "screened"]
    for k in data["kernels"]:
        assert {"kernel", "ate_m", "seconds", "iterations", "precision", "recall"} <= set(k)
    assert data["outliers"]["count"] == 40 and data["outliers"]["seed"] == 2
    by = {k["kernel"]: k for k in data["kernels"]}
    free = data["outlier_free"]["ate_m"]
    assert by["screened"]["ate_m"] == pytest.approx(free, rel=1e-3)
    assert by["screened"]["precision"] == 1.0 and by["screened"]["recall"] == 1.0
    assert by["none"]["ate_m"] > 10 * free and by["none"]["recall"] == 1.0  # L2 accepts everything
    assert by["none"]["precision"] == pytest.approx(81 / 121)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_ground_truth_the_outlier_free_optimum_serves(files, capsys):
    out = files / "n.json"
    assert main(["compare-kernels", str(files / "g.g2o"), "--kernels", "none", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    # nothing injected: the graph is scored as given, against its own L2 optimum (and says so)
    assert data["ground_truth"] == "L2 optimum of the graph as given" and data["outliers"]["count"] == 0
    assert data["kernels"][0]["ate_m"] < 1e-6 and "outlier_free" not in data
    assert data["odometry_only"]["ate_m"] > 1e-3


def test_outlier_percent(files, capsys):
    out = files / "p.json"
    assert main(["compare-kernels", str(files / "g.g2o"), "--outlier-percent", "10", "--outlier-mode", "local",
                 "--kernels", "cauchy", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["outliers"]["count"] == 8  # 10 % of 81 real loop closures


@pytest.mark.parametrize("args, needle", [
    (["--kernels", "sideways"], "unknown method"),
    (["--outliers", "-3"], "must be >= 0"),
    (["--mix", "random"], "MODE:COUNT"),
    (["--ground-truth", "NOFILE"], "no such file"),
])
def test_bad_arguments_are_one_line_errors(files, capsys, args, needle):
    args = [str(files / a) if a == "NOFILE" else a for a in args]
    assert main(["compare-kernels", str(files / "g.g2o"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_ground_truth_for_another_graph_names_the_file(files, tmp_path, capsys):
    other = tmp_path / "other.tum"
    other.write_text("".join(f"{1000 + k} {k} 0 0 0 0 0 1\n" for k in range(5)))
    assert main(["compare-kernels", str(files / "g.g2o"), "--ground-truth", str(other)]) == 2
    err = capsys.readouterr().err.strip()
    assert f"error: {other}: only 0 of the" in err  # the message names the ground-truth file first
    assert "ids 1000–1004" in err and "\n" not in err


def test_entry_point_subprocess(files):
    exe = Path(sys.executable).with_name("rsm-graph")
    bad = files / "bad.g2o"
    bad.write_text("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    res = subprocess.run([str(exe), "compare-kernels", str(bad)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"{bad}:2:" in res.stderr and res.stderr.count("\n") == 1


def test_ground_truth_formats(tmp_path):
    (tmp_path / "nodes.dat").write_text("0 0 0\n1 0 0\n2 0 1.5\n")
    assert read_ground_truth(tmp_path / "nodes.dat")[2][2] == 1.5
    (tmp_path / "gt.g2o").write_text("VERTEX_SE2 4 1 2 3\nVERTEX_SE2 9 0 0 0\n")
    assert sorted(read_ground_truth(tmp_path / "gt.g2o")) == [4, 9]
    # a noise-free edges-only graph: composed along its odometry
    (tmp_path / "edges.txt").write_text("EDGE2 0 1 1 0 0 50 0 0 50 0 100\nEDGE2 1 2 1 0 0 50 0 0 50 0 100\n")
    np.testing.assert_allclose(read_ground_truth(tmp_path / "edges.txt")[2], [2, 0, 0])
    write_tum(tmp_path / "bad.tum", np.array([0.0, 1.5]), np.zeros((2, 3)))
    with pytest.raises(InputError, match="vertex ids as stamps"):
        read_ground_truth(tmp_path / "bad.tum")
    (tmp_path / "odd.txt").write_text("1 2 3 4\n")
    with pytest.raises(InputError, match="unrecognised ground truth"):
        read_ground_truth(tmp_path / "odd.txt")


def test_m3500_protocol_on_real_data(shared_data):
    """The issue's scenario with our method only (the slow kernels run in benchmarks/kernels.py)."""
    from rsm_graph.io.g2o import read_graph
    from rsm_graph.study.compare import compare
    from rsm_graph.study.outliers import parse_specs

    pg = shared_data / "posegraph" / "vertigo"
    graph = read_graph(pg / "manhattan-olson" / "manhattanOlson3500.g2o")
    truth = read_ground_truth(pg / "manhattan-groundtruth" / "manhattanOlson3500_nodes_groundTruth.dat")
    rep = compare(graph, ["screened"], truth=truth, specs=parse_specs("random:1000,local-group:200"), seed=0)
    free = rep["outlier_free"]["ate_m"]
    assert free == pytest.approx(0.794, abs=0.001)  # the outlier-free L2 figure
    ours = rep["kernels"][0]
    assert ours["ate_m"] <= 1.02 * free
    assert ours["precision"] > 0.99 and ours["recall"] > 0.99


def test_graph_as_given_with_a_strided_truth(tmp_path, capsys):
    """--outliers 0 and a truth of every 2nd pose: scored on those, no undefined columns, decisions listed."""
    graph, truth = square_laps(laps=3, side=10, seed=1)
    write_g2o(tmp_path / "g.g2o", graph)
    ks = [k for k in sorted(truth) if k % 2 == 0]
    write_tum(tmp_path / "half.tum", np.array([k // 2 for k in ks], dtype=float), np.array([truth[k] for k in ks]))
    out = tmp_path / "r.json"
    assert main(["compare-kernels", str(tmp_path / "g.g2o"), "--ground-truth", str(tmp_path / "half.tum"),
                 "--gt-stride", "2", "--outliers", "0", "--kernels", "none,verified", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"ATE scored on {len(ks)} of {len(truth)} vertices" in text
    assert "× free" not in text and "recall" not in text.split("\n")[3] and "odometry alone" in text
    data = json.loads(out.read_text())
    assert "outlier_free" not in data and data["scored"]["vertices"] == len(ks)
    by = {k["kernel"]: k for k in data["kernels"]}
    assert by["none"]["precision"] is None and by["none"]["outliers_accepted"] is None
    n_lc = int((~graph.odometry_mask()).sum())
    lcs = [k for k, o in enumerate(graph.odometry_mask()) if not o]
    assert by["none"]["accepted_edges"] == lcs and by["none"]["accepted"] == n_lc
    assert set(by["verified"]["accepted_edges"]) <= set(lcs)
    # scored on the right vertices: the same truth unstrided covers other ids and gives another ATE
    assert main(["compare-kernels", str(tmp_path / "g.g2o"), "--ground-truth", str(tmp_path / "half.tum"),
                 "--outliers", "0", "--kernels", "none", "--json", str(tmp_path / "w.json")]) == 0
    wrong = json.loads((tmp_path / "w.json").read_text())
    assert "truth ids 0–" in capsys.readouterr().out
    assert wrong["kernels"][0]["ate_m"] > 10 * by["none"]["ate_m"]


def test_gt_stride_needs_a_ground_truth(files, capsys):
    assert main(["compare-kernels", str(files / "g.g2o"), "--gt-stride", "10"]) == 2
    assert "--gt-stride" in capsys.readouterr().err
