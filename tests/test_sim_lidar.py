"""The simulated LiDAR: exact ranges on known geometry, range_max for no return, offset, mover labels."""
import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.sim.lidar import LidarConfig, laser_pose, measure

WALL = np.array([[5.0, -10.0, 5.0, 10.0]])  # the line x = 5
NONE = np.zeros((0, 3))


def _measure(cfg, pose, segs=WALL, cirs=NONE, mseg=None, mcir=None, seed=0):
    mseg = np.zeros(len(segs), bool) if mseg is None else mseg
    mcir = np.zeros(len(cirs), bool) if mcir is None else mcir
    return measure(cfg, np.asarray(pose, float), segs, cirs, mseg, mcir, np.random.default_rng(seed))


def test_noiseless_ranges_to_a_wall_are_exact():
    cfg = LidarConfig(beams=181, fov_deg=180, range_noise=0.0, dropout=0.0, range_max=30)
    r, _ = _measure(cfg, (0, 0, 0))
    a = cfg.angles()
    front = np.abs(a) < np.deg2rad(60)
    assert np.allclose(r[front], np.round(5.0 / np.cos(a[front]), 3), atol=1e-12)
    # beams at ±90° run parallel to the wall: no return, reported as range_max
    assert r[0] == cfg.range_max and r[-1] == cfg.range_max


def test_beam_angles_span_the_fov_symmetrically():
    cfg = LidarConfig(beams=360, fov_deg=270)
    a = cfg.angles()
    assert len(a) == 360 and np.isclose(a[0], -np.deg2rad(135)) and np.isclose(a[-1], np.deg2rad(135))
    assert np.isclose(cfg.resolution_deg(), 270 / 359)


def test_beyond_max_range_and_dropouts_report_range_max():
    cfg = LidarConfig(beams=11, fov_deg=10, range_noise=0.0, dropout=0.0, range_max=4.0)
    r, _ = _measure(cfg, (0, 0, 0))
    assert np.all(r == 4.0)
    r, _ = _measure(LidarConfig(beams=11, fov_deg=10, dropout=1.0), (0, 0, 0))
    assert np.all(r == 20.0)


def test_range_noise_has_the_configured_spread():
    cfg = LidarConfig(beams=2000, fov_deg=20, range_noise=0.05, dropout=0.0)
    r, _ = _measure(cfg, (0, 0, 0))
    err = r - 5.0 / np.cos(cfg.angles())
    assert abs(np.std(err) - 0.05) < 0.005 and abs(np.mean(err)) < 0.005


def test_mounting_offset_moves_and_turns_the_laser():
    cfg = LidarConfig(beams=3, fov_deg=2, range_noise=0.0, dropout=0.0, offset=(1.0, 0.0, 90.0))
    base = np.array([0.0, 0.0, -np.pi / 2])  # base faces -y; laser mounted 1 m ahead, turned back to +x
    lp = laser_pose(base, cfg)
    assert np.allclose(lp, [0.0, -1.0, 0.0])
    r, _ = _measure(cfg, lp)
    assert np.isclose(r[1], 5.0)


def test_returns_from_movers_are_labelled_and_static_ones_not():
    cfg = LidarConfig(beams=181, fov_deg=180, range_noise=0.0, dropout=0.0)
    person = np.array([[2.0, 0.0, 0.3]])
    r, on = _measure(cfg, (0, 0, 0), cirs=person, mcir=np.array([True]))
    a = cfg.angles()
    hits_person = np.abs(np.sin(a)) * 2.0 < 0.3 - 1e-6
    hits_person &= np.cos(a) > 0
    assert np.array_equal(on, hits_person) and on.sum() >= 5
    assert np.all(r[on] < 2.0) and np.all(r[~on & (np.abs(a) < 1.0)] > 4.9)
    # the same circle as static geometry: same ranges, no labels
    r2, on2 = _measure(cfg, (0, 0, 0), cirs=person, mcir=np.array([False]))
    assert np.array_equal(r, r2) and not on2.any()


def test_a_dropped_mover_return_is_not_labelled():
    cfg = LidarConfig(beams=50, fov_deg=5, range_noise=0.0, dropout=1.0)
    _, on = _measure(cfg, (0, 0, 0), cirs=np.array([[2.0, 0.0, 1.0]]), mcir=np.array([True]))
    assert not on.any()


@pytest.mark.parametrize("pose", [(0.3, -0.2, 0.4), (-1.0, 2.0, -0.3)])
def test_points_from_ranges_lie_on_the_wall_in_world_frame(pose):
    cfg = LidarConfig(beams=91, fov_deg=60, range_noise=0.0, dropout=0.0)
    r, _ = _measure(cfg, pose)
    a = cfg.angles()
    ok = r < cfg.range_max
    pts = se2.transform_points(np.asarray(pose), np.column_stack([r * np.cos(a), r * np.sin(a)])[ok])
    assert np.allclose(pts[:, 0], 5.0, atol=2e-3)  # ranges are rounded to the millimetre
