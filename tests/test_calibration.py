"""Beam-spacing self-calibration: the drift measure, the search, and recovery of a mis-stated spacing."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.calibration import (calibrate_beam_spacing, local_minima, parabola_vertex, scale_grid,
                                   search_scales, stored_spacing_deg, window_drift)
from rsm_graph.cli import main as cli
from rsm_graph.errors import RsmError
from rsm_graph.config import PipelineConfig


def _line(n=201, speed=1.0, yaw_rate=0.0, scale=1.0):
    """A trajectory at 10 Hz driving along its own x axis; heading turns at yaw_rate (rad/s)."""
    t = np.arange(n) * 0.1
    poses = np.zeros((n, 3))
    for k in range(1, n):
        step = np.array([0.1 * speed * scale, 0.0, 0.1 * yaw_rate])
        poses[k] = se2.compose(poses[k - 1], step)
    return t, poses


def test_window_drift_is_zero_for_identical_trajectories():
    t, p = _line()
    assert window_drift(t, p, t, p, span=5.0) == (0.0, 0.0)


def test_window_drift_measures_a_scale_error_and_a_yaw_rate_error():
    t, ref = _line()
    _, longer = _line(scale=1.01)
    m, deg = window_drift(t, ref, t, longer, span=5.0)
    assert m == pytest.approx(0.01 * 5.0, rel=1e-6)  # 1 % of 5 m in every window
    assert deg == pytest.approx(0.0, abs=1e-9)
    _, turning = _line(yaw_rate=np.radians(0.2))
    m, deg = window_drift(t, ref, t, turning, span=5.0)
    assert deg == pytest.approx(0.2 * 5.0, rel=1e-6)
    assert m > 0.0


def test_window_drift_refuses_other_stamps_and_too_long_a_span():
    t, p = _line()
    with pytest.raises(ValueError, match="same stamps"):
        window_drift(t, p, t + 0.05, p, span=5.0)
    with pytest.raises(ValueError, match="shorter than the span"):
        window_drift(t, p, t, p, span=100.0)


def test_parabola_vertex():
    xs = [0.98, 0.99, 1.0, 1.01]
    assert parabola_vertex(xs, [(x - 0.9937) ** 2 + 1 for x in xs]) == pytest.approx(0.9937, abs=1e-9)
    assert parabola_vertex(xs, [4, 3, 2, 1]) == 1.01  # lowest at the end: no extrapolation
    assert parabola_vertex([1, 2, 3], [1, 0, 1]) == pytest.approx(2.0)


def test_search_scales_finds_the_minimum_between_grid_points_in_two_batches():
    calls = []

    def evaluate(scales):
        calls.append(list(scales))
        return [(s - 1.0063) ** 2 for s in scales]

    best, seen = search_scales(evaluate)
    assert best == pytest.approx(1.0063, abs=1e-9)
    assert len(calls) == 2
    assert calls[1] == pytest.approx([1.0025, 1.0075])  # ± half a step around the best grid scale (1.005)
    assert len(seen) == 11


def test_calibration_needs_loop_closures(tmp_path):
    cfg = PipelineConfig()
    cfg = dataclasses.replace(cfg, loop_closure=dataclasses.replace(cfg.loop_closure, enabled=False))
    with pytest.raises(RsmError, match="loop_closure.enabled"):
        calibrate_beam_spacing(tmp_path / "none.clf", cfg)


@pytest.fixture(scope="module")
def office_log(tmp_path_factory):
    """Two minutes round the simulated office (1.5 laps, no movers): 181 beams at exactly 1° over 180°."""
    from rsm_graph.sim.lidar import LidarConfig
    from rsm_graph.sim.simulate import SimConfig, simulate
    from rsm_graph.sim.world import load_world

    _, paths = simulate(load_world("office"), SimConfig(duration=120.0, movers=False,
                                                        lidar=LidarConfig(beams=181, fov_deg=180.0)),
                        seed=1, out_dir=tmp_path_factory.mktemp("office"))
    return paths["log"]


def test_a_mis_stated_spacing_is_recovered_from_the_log_alone(office_log):
    """The config states 1 % too wide a spacing; the calibration, starting from it, finds the true 1°."""
    cfg = PipelineConfig()
    assert stored_spacing_deg(office_log, cfg) == pytest.approx(1.0)
    wrong = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, beam_spacing_deg=1.01))
    lines = []
    cal = calibrate_beam_spacing(office_log, wrong, workers=2, coarse=(0.98, 0.99, 1.0, 1.01, 1.02),
                                 report=lines.append)
    assert cal.configured_deg == pytest.approx(1.01)
    assert cal.estimate_deg == pytest.approx(1.0, abs=0.002)
    assert not cal.at_edge and len(cal.minima_deg) == 1
    assert cal.drift_ratio > 1.5  # the stated spacing drifts clearly more than the best one
    assert len(cal.points) == 7 and len(lines) == 8  # reference + 5 coarse + 2 refinement runs


def test_calibrate_command_writes_the_sensor_section(office_log, tmp_path, capsys):
    out = tmp_path / "sensor.yaml"
    # a three-point grid (the search itself is tested above) keeps this test short
    assert cli(["calibrate", str(office_log), "--out", str(out), "--no-progress", "--workers", "2",
                "--range", "0.5", "--step", "0.5"]) == 0
    text = out.read_text()
    assert "beam_spacing_deg:" in text
    import yaml

    value = yaml.safe_load(text)["sensor"]["beam_spacing_deg"]
    assert value == pytest.approx(1.0, abs=0.003)
    assert "beam spacing:" in capsys.readouterr().out


def test_calibrate_command_rejects_bad_arguments(office_log, tmp_path, capsys):
    assert cli(["calibrate", str(tmp_path / "missing.clf")]) != 0
    assert "no such file" in capsys.readouterr().err
    out = tmp_path / "sensor.yaml"
    assert cli(["calibrate", str(office_log), "--step", "0", "--out", str(out)]) != 0
    assert "--range/--step" in capsys.readouterr().err
    assert not out.exists()


def test_local_minima():
    assert local_minima([3, 2, 1, 2, 3]) == [2]
    assert local_minima([3, 1, 2, 1.5, 3]) == [1, 3]
    assert local_minima([1, 2, 3]) == [0]  # at the end


def test_scale_grid():
    assert scale_grid(1.0, 0.5) == pytest.approx((0.99, 0.995, 1.0, 1.005, 1.01))
    with pytest.raises(ValueError, match="step"):
        scale_grid(0.2, 0.5)


def test_a_log_without_loop_closures_is_a_clear_error(tmp_path, capsys):
    """A corridor driven once closes no loop: nothing to tell drift from geometry, so no estimate."""
    from rsm_graph.sim.simulate import SimConfig, simulate
    from rsm_graph.sim.world import load_world

    _, paths = simulate(load_world("corridor"), SimConfig(duration=15.0, movers=False), seed=1, out_dir=tmp_path)
    out = tmp_path / "sensor.yaml"
    assert cli(["calibrate", str(paths["log"]), "--out", str(out), "--no-progress"]) != 0
    err = capsys.readouterr().err
    assert "closed no loop" in err and "Traceback" not in err
    assert not out.exists()
