"""Whole simulated logs: reproducible bytes, readable by our readers, ground truth consistent with the
relations, labels round-trip, and the embedded demo log regenerates bit-identically."""
import subprocess
import sys

import numpy as np
import pytest

from rsm_graph import cli, se2
from rsm_graph.io.relations import read_relations
from rsm_graph.io.scans import read_scans
from rsm_graph.io.tum import read_tum
from rsm_graph.metrics import relation_error
from rsm_graph.sim.simulate import SimConfig, generate, output_paths, read_labels, simulate
from rsm_graph.sim.world import load_world

# the documented command that made data/ (README, "Embedded demo log")
DEMO_ARGS = ["simulate", "warehouse", "--seed", "1", "--name", "demo"]
SHORT = SimConfig(duration=12.0)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    log, paths = simulate(load_world("warehouse"), SHORT, seed=4, out_dir=out, name="w")
    return log, paths


def test_same_seed_same_bytes_other_seed_other_bytes(short_run, tmp_path):
    _, paths = short_run
    _, again = simulate(load_world("warehouse"), SHORT, seed=4, out_dir=tmp_path / "a", name="w")
    _, other = simulate(load_world("warehouse"), SHORT, seed=5, out_dir=tmp_path / "b", name="w")
    for key in paths:
        assert paths[key].read_bytes() == again[key].read_bytes(), key
    assert paths["log"].read_bytes() != other["log"].read_bytes()


def test_written_log_reads_back_exactly(short_run):
    log, paths = short_run
    scans = list(read_scans(paths["log"]))
    assert len(scans) == len(log.stamps) == 121
    assert np.allclose([s.stamp for s in scans], log.stamps, atol=1e-9, rtol=0)
    assert np.array_equal(np.array([s.ranges for s in scans]), log.ranges)
    assert np.allclose([s.odom_xyt() for s in scans], log.odom, atol=1e-9)
    assert np.allclose(scans[0].angles, log.lidar.angles(), atol=1e-12)
    assert np.allclose(se2.from_pose2(scans[0].laser_offset), log.lidar.offset_pose())
    assert scans[0].range_max == log.lidar.range_max
    # no return is written as range_max and read as invalid
    assert np.array_equal(np.array([s.valid for s in scans]), log.ranges < log.lidar.range_max)


def test_ground_truth_satisfies_its_relations_and_odometry_does_not(short_run):
    log, paths = short_run
    rel = read_relations(paths["relations"])
    assert len(rel) > 10
    stamps, gt = read_tum(paths["gt"])
    exact = relation_error(stamps, gt, rel)
    assert exact.n_missing == 0 and exact.trans_mean < 1e-5 and exact.rot_mean_deg < 1e-4
    odo = relation_error(log.stamps, se2.compose(log.odom, log.lidar.offset_pose()), rel)
    assert odo.trans_mean > 10 * exact.trans_mean + 1e-3
    _, base = read_tum(paths["gt_base"])
    assert np.allclose(se2.compose(base, log.lidar.offset_pose()), gt, atol=1e-9)


def test_mover_labels_round_trip_and_match_the_returns(short_run):
    log, paths = short_run
    stamps, mask = read_labels(paths["labels"])
    assert np.array_equal(mask, log.on_mover) and np.allclose(stamps, log.stamps)
    assert mask.any()
    # a labelled beam is a real return (never a no-return range_max)
    assert np.all(log.ranges[mask] < log.lidar.range_max)


def test_movers_off_means_no_labels_and_static_returns_unchanged(short_run):
    log, _ = short_run
    static = generate(load_world("warehouse"), SimConfig(duration=12.0, movers=False), seed=4)
    assert not static.on_mover.any()
    # same noise streams: beams that hit static geometry in both runs read the same range
    same = ~log.on_mover & (log.ranges < 20) & (static.ranges < 20)
    assert np.mean(log.ranges[same] == static.ranges[same]) > 0.95


def test_warehouse_movers_occlude_up_to_a_large_share():
    log = generate(load_world("warehouse"), SimConfig(duration=40.0), seed=1)
    returns = (log.ranges < log.lidar.range_max).sum(axis=1)
    share = log.on_mover.sum(axis=1) / returns
    assert share.max() > 0.3          # the crowd
    assert np.median(share) < 0.2     # but most scans see mostly static structure


def test_demo_log_regenerates_bit_identically(repo_root, tmp_path):
    assert cli.main(DEMO_ARGS + ["--out", str(tmp_path)]) == 0
    for key, path in output_paths(tmp_path, "demo").items():
        committed = repo_root / "data" / path.name
        assert committed.read_bytes() == path.read_bytes(), f"data/{path.name} differs from its regeneration"


def test_simulate_entry_point_runs(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "rsm_graph.cli", "simulate", "corridor", "--duration", "2",
                           "--seed", "3", "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "simulated 21 scans" in proc.stdout and (tmp_path / "corridor.clf.gz").exists()


def test_bad_sim_config_key_is_reported(tmp_path, capsys):
    cfg = tmp_path / "sim.yaml"
    cfg.write_text("lidar:\n  beam: 10\n")
    assert cli.main(["simulate", "corridor", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "lidar.beam" in err and "beams" in err and not (tmp_path / "o").exists()
