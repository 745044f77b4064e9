"""The pipeline end to end on a short slice of a real log, plus config loading and failure modes."""
from __future__ import annotations

import gzip
import json
import subprocess
import sys

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.atomic import OUTPUT_MARKER, atomic_directory
from rsm_graph.cli import main as cli
from rsm_graph.errors import ConfigError, RsmError
from rsm_graph.config import PipelineConfig, load_config
from rsm_graph.pipeline import run_pipeline

NO_PICTURES = "output:\n  map: false\n  png: false\n"


@pytest.fixture(scope="module")
def short_log(shared_data, tmp_path_factory):
    """The first 150 scans of the raw MIT CSAIL CARMEN log (a test input, outside the repo)."""
    out = tmp_path_factory.mktemp("log") / "mit150.clf"
    lines = []
    with gzip.open(shared_data / "radish" / "mit-csail" / "mit-csail.clf.gz", "rt") as fh:
        for line in fh:
            if line.startswith("FLASER"):
                lines.append(line)
            if len(lines) == 150:
                break
    out.write_text("".join(lines))
    return out


def test_default_yaml_is_the_builtin_default(repo_root):
    assert load_config(repo_root / "configs" / "default.yaml") == PipelineConfig()


def test_config_errors_name_the_key_and_list_valid_keys(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("loop_closure:\n  radius: 3\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: unknown config key loop_closure.radius; valid keys"
                                          r".*search_radius"):
        load_config(bad)
    bad.write_text("backend:\n  kernel: huberr\n")
    with pytest.raises(ConfigError, match="backend.kernel"):
        load_config(bad)
    bad.write_text("keyframes:\n  distance: fast\n")
    with pytest.raises(ConfigError, match="keyframes.distance: expected a number"):
        load_config(bad)


def test_run_writes_every_output_with_one_pose_per_scan(short_log, tmp_path):
    out = tmp_path / "out"
    assert cli(["run", str(short_log), "--out", str(out), "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"trajectory.tum", "keyframes.tum", "keyframes_covariance.txt", "graph.g2o", "map.pgm", "map.yaml",
            "trajectory.png", "report.json", "report.html"} <= names
    # one covariance per keyframe, same stamps, positive definite, growing away from the fixed first keyframe
    from rsm_graph.io.covariance import read_covariances
    from rsm_graph.io.tum import read_tum

    kf_stamps, _ = read_tum(out / "keyframes.tum")
    cov_stamps, covs = read_covariances(out / "keyframes_covariance.txt")
    np.testing.assert_array_equal(cov_stamps, kf_stamps)
    assert np.all(np.linalg.eigvalsh(covs[1:])[:, 0] > 0) and np.all(np.abs(covs[0]) < 1e-9)
    assert np.trace(covs[-1][:2, :2]) > np.trace(covs[1][:2, :2])
    traj = [l for l in (out / "trajectory.tum").read_text().splitlines() if not l.startswith("#")]
    assert len(traj) == 150
    report = json.loads((out / "report.json").read_text())
    assert report["scans"] == 150
    assert report["keyframes"] >= 2
    assert set(report["timings_s"]) >= {"read", "matching", "loop_closure", "optimization", "outputs", "total"}
    assert set(report["cpu_s"]) == set(report["timings_s"])  # CPU seconds of the same stages
    assert 0 < report["cpu_s"]["matching"] <= report["cpu_s"]["total"]
    assert report["config"]["backend"]["kernel"] == "geman_mcclure"
    assert report["torn_intervals"] == []  # a short slice: no loop closure can pull the chain apart
    q = report["quality"]
    assert q["keyframe_steps"] == report["keyframes"] - 1 and q["covariance_frame"] == "world"
    assert q["match_summary"]["edges"] == report["edges"]["match"]
    assert q["odometry_only_steps"] == report["edges"]["keyframe_matches"]["dropped"]
    assert q["position_sigma_m"]["max"] > 0
    assert q["match_summary"]["standardized_edges"] > 0 and "quality" in report["timings_s"]
    import gtsam

    graph, initial = gtsam.readG2o(str(out / "graph.g2o"), False)
    assert initial.size() == report["keyframes"]


def test_two_runs_give_the_same_trajectory_and_match_relations(short_log, shared_data):
    from rsm_graph.io.relations import read_relations
    from rsm_graph.metrics import relation_error

    cfg = load_config(overrides={"output": {"map": False, "png": False}})
    a = run_pipeline(short_log, cfg, progress=False)
    b = run_pipeline(short_log, cfg, progress=False)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert len(a.stamps) == 150 and np.all(np.isfinite(a.poses))
    rel = read_relations(shared_data / "radish" / "mit-csail" / "mit-csail.relations")
    err = relation_error(a.stamps, a.poses, rel)
    odo = relation_error(a.stamps, np.array([se2.from_pose2(s.odom) for s in _scans(short_log)]), rel)
    assert err.n_used >= 40
    # scan matching must beat raw odometry on the local relations of this slice (median-dominated)
    assert err.rot_mean_deg < 0.6 * odo.rot_mean_deg, (err, odo)


def _scans(path):
    from rsm_graph.io.scans import read_scans

    return list(read_scans(path))


def test_too_short_log_is_a_clear_error_and_leaves_no_output(short_log, tmp_path, capsys):
    one = tmp_path / "one.clf"
    one.write_text(short_log.read_text().splitlines(keepends=True)[0])
    out = tmp_path / "out"
    assert cli(["run", str(one), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "too short to match" in err and err.count("\n") == 1
    assert not out.exists()
    assert [p for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_failure_while_writing_leaves_previous_output_untouched(short_log, tmp_path, monkeypatch):
    out = tmp_path / "out"
    with atomic_directory(out, "run") as d:  # an earlier output folder of `run`, which a run may replace
        (d / "old.txt").write_text("previous run")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(NO_PICTURES)

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr("rsm_graph.io.g2o.write_g2o", boom)
    assert cli(["run", str(short_log), "--config", str(cfg), "--out", str(out), "--no-progress"]) == 130
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_MARKER, "old.txt"]
    assert [p for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_entry_point_bad_config_is_one_line_without_traceback(short_log, tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("edge_policy:\n  min_inlier_ratio: 2\n")
    proc = subprocess.run([sys.executable, "-m", "rsm_graph.cli", "run", str(short_log), "--config", str(cfg),
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "edge_policy.min_inlier_ratio" in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_missing_log_is_a_clear_error(tmp_path, capsys):
    assert cli(["run", str(tmp_path / "nope.bag"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.mark.parametrize("optimizer", ["isam2", "gnc_tls"])
def test_other_optimizers_run_the_pipeline(short_log, shared_data, optimizer):
    from rsm_graph.io.relations import read_relations
    from rsm_graph.metrics import relation_error

    cfg = load_config(overrides={"output": {"map": False, "png": False}, "backend": {"optimizer": optimizer}})
    res = run_pipeline(short_log, cfg, progress=False)
    assert res.report.backend.optimizer == optimizer and res.report.backend.fallback is None
    assert np.all(np.isfinite(res.poses)) and len(res.poses) == 150
    # and they solve the graph as well as LM does (the same bar as for LM below)
    rel = read_relations(shared_data / "radish" / "mit-csail" / "mit-csail.relations")
    err = relation_error(res.stamps, res.poses, rel)
    odo = relation_error(res.stamps, np.array([s.odom for s in _scans(short_log)]), rel)
    assert err.n_used >= 40
    assert err.rot_mean_deg < 0.6 * odo.rot_mean_deg and err.trans_mean < odo.trans_mean, (err, odo)


def test_indeterminant_system_falls_back_to_the_front_end_estimate(short_log, monkeypatch):
    from rsm_graph.backend.optimize import BackendError

    def fail(*a, **k):
        raise BackendError("the pose graph is under-constrained (GTSAM: indeterminant linear system)")

    cfg = load_config(overrides={"output": {"map": False, "png": False}})
    monkeypatch.setattr("rsm_graph.backend.loop_closer.optimize", fail)
    res = run_pipeline(short_log, cfg, progress=False)
    assert "under-constrained" in res.report.backend.fallback
    initial = np.array([res.graph.nodes[k] for k in sorted(res.graph.nodes)])
    np.testing.assert_array_equal(res.keyframe_poses, initial)
    strict = load_config(overrides={"output": {"map": False, "png": False}, "backend": {"fallback_to_initial": False}})
    with pytest.raises(RsmError, match="under-constrained"):
        run_pipeline(short_log, strict, progress=False)


def test_corridor_log_uses_odometry_along_the_corridor(tmp_path):
    """A featureless corridor: every match is degenerate; odometry must carry the motion along it."""
    from rsm_graph.io.tum import read_tum
    from rsm_graph.metrics import ate
    from rsm_graph.sim.simulate import SimConfig, simulate
    from rsm_graph.sim.world import load_world

    log, paths = simulate(load_world("corridor"), SimConfig(duration=25.0, movers=False), seed=1,
                          out_dir=tmp_path, name="c")
    res = run_pipeline(paths["log"], load_config(overrides={"output": {"map": False, "png": False}}),
                       progress=False)
    edges = res.report.edges
    assert edges.keyframe_matches.degenerate >= 0.9 * (res.report.keyframes - 1)
    # the quality section finds the corridor as one or a few degenerate stretches covering it
    q = res.report.quality
    assert q.degenerate_steps == edges.keyframe_matches.degenerate
    assert q.degenerate_stretches and sum(s.keyframes[1] - s.keyframes[0] for s in q.degenerate_stretches) \
        == q.degenerate_steps
    assert all(res.keyframe_stamps[0] <= s.stamps[0] < s.stamps[1] <= res.keyframe_stamps[-1]
               for s in q.degenerate_stretches)
    _, gt = read_tum(paths["gt"])
    est = ate(res.poses, gt).rmse
    odo = ate(log.odom, log.truth).rmse
    # the matches pin the lateral position and heading, odometry the position along the corridor: together
    # no worse than odometry alone, though the scans cannot see motion along the corridor
    assert est < odo, (est, odo)
    assert res.report.keyframes > 20  # the robot drove ~25 m: keyframes must follow the odometry


def test_torn_intervals_reach_the_report_and_a_warning(short_log, tmp_path, monkeypatch, capsys):
    import rsm_graph.backend.loop_closer as loop_closer
    from rsm_graph.backend.consistency import TornInterval

    # the short slice has no tear of its own (see above); stand in one found by the real check's interface
    tear = TornInterval(1, 2, {"match": 900.0, "odometry": 40.0}, 0.42, 3.0)
    monkeypatch.setattr(loop_closer, "torn_intervals", lambda graph, keys, poses, thr: [tear])
    out = tmp_path / "out"
    cfg = tmp_path / "c.yaml"
    cfg.write_text(NO_PICTURES)
    assert cli(["run", str(short_log), "--out", str(out), "--config", str(cfg), "--no-progress"]) == 0
    (torn,) = json.loads((out / "report.json").read_text())["torn_intervals"]
    assert torn["keyframes"] == [1, 2] and torn["translation_m"] == 0.42 and torn["chi2"]["match"] == 900.0
    err = capsys.readouterr().err
    assert "1 keyframe interval(s)" in err and "largest 0.42 m" in err
