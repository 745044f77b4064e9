"""`rsm-graph demo` end to end on a short simulated log (the full demo log takes about a minute)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rsm_graph import cli
from rsm_graph.io.tum import read_tum
from rsm_graph.metrics import ate
from rsm_graph.sim.evaluate import detection_scores


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo")
    assert cli.main(["simulate", "warehouse", "--seed", "2", "--duration", "25", "--out", str(d), "--name", "w"]) == 0
    return d / "w.clf.gz"


def test_demo_writes_outputs_and_a_summary(short_log, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["demo", "--log", str(short_log), "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    for needle in ("scans 251", "loop closures:", "robust default", "L2, no edge policy", "odometry only",
                   "dynamic points", "precision", "recall", str(out)):
        assert needle in text
    for name in ("trajectory.tum", "trajectory_l2.tum", "keyframes.tum", "graph.g2o", "map.pgm", "map.yaml",
                 "trajectory.png", "report.json", "demo.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "demo.json").read_text())
    scores = summary["scores"]
    stamps, poses = read_tum(out / "trajectory.tum")
    assert len(stamps) == 251
    # the printed scores are those of the written trajectories against the ground truth
    _, gt = read_tum(short_log.with_name("w.gt.tum"))
    for label, name in (("robust default", "trajectory.tum"), ("L2, no edge policy", "trajectory_l2.tum")):
        _, est = read_tum(out / name)
        assert np.isclose(scores[label]["ate_rmse_m"], ate(est, gt).rmse, rtol=1e-9), label
        assert f"{scores[label]['ate_rmse_m']:8.3f}m" in text
    assert scores["robust default"]["ate_rmse_m"] < scores["odometry only"]["ate_rmse_m"]
    # the demo's headline: the robust default beats plain L2 without the edge policy
    assert scores["robust default"]["ate_rmse_m"] < scores["L2, no edge policy"]["ate_rmse_m"]
    det = summary["dynamic_points"]
    assert det["mover_points"] > 0 and 0.0 <= det["precision"] <= 1.0 and 0.0 <= det["recall"] <= 1.0
    assert det["true_positives"] + det["false_negatives"] == det["mover_points"]


def test_demo_without_companion_files_fails_cleanly(short_log, tmp_path):
    lonely = tmp_path / "lonely.clf.gz"
    lonely.write_bytes(short_log.read_bytes())
    proc = subprocess.run([sys.executable, "-m", "rsm_graph.cli", "demo", "--log", str(lonely), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "lonely.gt.tum" in lines[0] and "rsm-graph simulate" in lines[0]
    assert not (tmp_path / "out").exists()


def test_detection_scores_by_hand():
    flags = np.array([True, True, False, False, True])
    truth = np.array([True, False, True, False, True])
    d = detection_scores(flags, truth)
    assert (d.true_positives, d.false_positives, d.false_negatives) == (2, 1, 1)
    assert np.isclose(d.precision, 2 / 3) and np.isclose(d.recall, 2 / 3) and np.isclose(d.f1(), 2 / 3)


def test_interrupted_demo_stops_its_baseline_process_and_leaves_nothing(short_log, tmp_path, monkeypatch, capsys):
    import multiprocessing

    def interrupted(*args, **kwargs):  # Ctrl-C while the robust run is going and the baseline still runs
        raise KeyboardInterrupt

    monkeypatch.setattr("rsm_graph.pipeline.run_pipeline", interrupted)
    out = tmp_path / "out"
    assert cli.main(["demo", "--log", str(short_log), "--out", str(out), "--no-progress"]) == 130
    assert multiprocessing.active_children() == []  # the baseline worker was stopped, not left running
    assert "interrupted" in capsys.readouterr().err and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
