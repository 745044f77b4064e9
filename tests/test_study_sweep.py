"""`rsm-graph sweep` on a Dask LocalCluster: results stream to CSV/JSON, failures reported, re-runs resume."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from rsm_graph.cli import main
from rsm_graph.errors import ConfigError
from rsm_graph.io.g2o import write_g2o
from rsm_graph.io.tum import write_tum
from rsm_graph.study.sweep import cells, load_sweep
from rsm_graph.study.synthetic import square_laps


@pytest.fixture()
def sweep_file(tmp_path):
    graph, truth = square_laps(laps=2, side=6, seed=0)
    write_g2o(tmp_path / "sq.g2o", graph)
    ids = sorted(truth)
    write_tum(tmp_path / "sq_gt.tum", np.array(ids, float), np.array([truth[k] for k in ids]))
    (tmp_path / "sweep.yaml").write_text(
        "graphs:\n"
        "  - {path: sq.g2o, ground_truth: sq_gt.tum}\n"
        "  - {path: missing.g2o, name: broken}\n"
        "kernels: [none, screened]\n"
        "outliers: ['none', 'random:10']\n"
        "seeds: [0, 1]\n"
        "output: out\n")
    return tmp_path / "sweep.yaml"


def test_sweep_on_local_cluster_streams_reports_failures_and_resumes(sweep_file, capsys):
    rc = main(["sweep", str(sweep_file), "--workers", "2"])
    assert rc == 1  # the broken graph's cells failed...
    out_dir = sweep_file.parent / "out"
    rows = list(csv.DictReader((out_dir / "results.csv").open()))
    # 2 graphs × 2 kernels × (1 clean + 2 seeds): every cell has a row
    assert len(rows) == 12
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(ok) == 6 and all(r["graph"] == "sq" for r in ok)  # ...and the rest went on
    assert len(failed) == 6 and all("no such file" in r["error"] for r in failed)
    clean_screened = next(r for r in ok if r["kernel"] == "screened" and r["outliers"] == "none")
    clean_l2 = next(r for r in ok if r["kernel"] == "none" and r["outliers"] == "none")
    # nothing injected: the graph is scored as given, so there is no outlier-free column to fill
    assert clean_screened["ate_outlier_free_m"] in ("", None)
    assert float(clean_screened["ate_m"]) == pytest.approx(float(clean_l2["ate_m"]), rel=1e-3)
    noisy = next(r for r in ok if r["kernel"] == "screened" and r["outliers"] != "none")
    assert float(noisy["ate_m"]) == pytest.approx(float(noisy["ate_outlier_free_m"]), rel=1e-3)
    data = json.loads((out_dir / "results.json").read_text())
    assert data["cells"] == 12 and data["ok"] == 6 and data["failed"] == 6
    printed = capsys.readouterr().out
    assert "6 to run" not in printed and "FAILED broken|" in printed

    # re-run: finished cells are skipped, only the failed ones run again
    (sweep_file.parent / "missing.g2o").write_bytes((sweep_file.parent / "sq.g2o").read_bytes())
    rc = main(["sweep", str(sweep_file), "--workers", "1"])
    assert rc == 0
    assert "6 already finished, 6 to run" in capsys.readouterr().out
    rows2 = list(csv.DictReader((out_dir / "results.csv").open()))
    assert len(rows2) == 12 and all(r["status"] == "ok" for r in rows2)
    assert [r for r in rows2 if r["graph"] == "sq"] == ok  # unchanged, not recomputed


def test_sweep_config_validation(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("graphs: [{path: a.g2o}]\nkernals: [none]\n")
    with pytest.raises(ConfigError, match="unknown config key kernals"):
        load_sweep(p)
    p.write_text("graphs: [{path: a.g2o}]\nkernels: [wobbly]\n")
    with pytest.raises(ConfigError, match="unknown method"):
        load_sweep(p)
    p.write_text("graphs: [{path: a.g2o}]\noutliers: ['random']\n")
    with pytest.raises(ConfigError, match="MODE:COUNT"):
        load_sweep(p)
    p.write_text("seeds: [0]\n")
    with pytest.raises(ConfigError, match="at least one entry"):
        load_sweep(p)
    p.write_text("graphs: [{path: a.g2o}]\nlogs: [{path: x.log}]\npipeline_configs: [null, c.yaml]\n"
                 "kernels: [none]\noutliers: ['none', 'random:5']\nseeds: [0, 1, 2]\n")
    cfg, out = load_sweep(p)
    cs = cells(cfg, out)
    assert out == tmp_path / "s_results"
    assert len(cs) == 3 * (1 + 3)  # (graph + 2 pipeline runs) × (clean once + 3 seeds)
    assert len({c["key"] for c in cs}) == len(cs)
    assert cfg.graphs[0].path == str(tmp_path / "a.g2o")
