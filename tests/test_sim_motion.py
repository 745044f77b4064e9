"""Robot motion and wheel odometry: the route is driven, and each odometry error term does what it says."""
import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.sim.motion import (MotionConfig, OdometryConfig, follow_waypoints, sample, slip_intervals,
                                  wheel_odometry)

PERFECT = OdometryConfig(scale_error=0.0, heading_drift_deg_per_m=0.0, yaw_scale_error=0.0, trans_noise=0.0,
                         rot_noise_deg=0.0, slip_per_min=0.0)


def _straight(length=10.0, dt=0.01, v=1.0):
    n = int(length / (v * dt))
    x = np.arange(n + 1) * v * dt
    return np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])


def test_follower_visits_every_waypoint_and_stops_at_the_last():
    wps = np.array([[0, 0], [5, 0], [5, 4], [0, 4], [0, 0.5]])
    cfg = MotionConfig()
    poses = follow_waypoints(wps, cfg)
    for w in wps[1:]:
        assert np.min(np.hypot(*(poses[:, :2] - w).T)) < cfg.tolerance + 1e-9
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert steps.max() <= cfg.speed * cfg.dt + 1e-9
    # the robot brakes before sharp corners: it never strays far from the rectangle's sides
    dist_to_path = np.minimum.reduce([np.abs(poses[:, 1]), np.abs(poses[:, 0] - 5), np.abs(poses[:, 1] - 4),
                                      np.abs(poses[:, 0])])
    assert dist_to_path.max() < 0.3


def test_perfect_odometry_equals_the_truth():
    truth = follow_waypoints(np.array([[0, 0], [3, 0], [3, 3]]), MotionConfig())
    odom = wheel_odometry(truth, 0.01, PERFECT, np.random.default_rng(0))
    assert np.allclose(odom, truth, atol=1e-9)


def test_vectorised_odometry_equals_sequential_composition():
    truth = follow_waypoints(np.array([[0, 0], [3, 0], [3, 3], [0, 1]]), MotionConfig())
    cfg = OdometryConfig(slip_per_min=30.0)
    rng = np.random.default_rng(3)
    slips = slip_intervals(len(truth) * 0.01, cfg, rng)
    odom = wheel_odometry(truth, 0.01, cfg, rng, slips)
    inc = se2.between(odom[:-1], odom[1:])
    seq = [odom[0]]
    for d in inc:
        seq.append(se2.compose(seq[-1], d))
    assert np.allclose(np.array(seq), odom, atol=1e-9)


def test_scale_error_stretches_distance():
    odom = wheel_odometry(_straight(10.0), 0.01, OdometryConfig(**{**PERFECT.__dict__, "scale_error": 0.05}),
                          np.random.default_rng(0))
    assert np.isclose(odom[-1, 0], 10.5) and np.allclose(odom[:, 1:], 0.0)


def test_heading_drift_grows_with_distance():
    cfg = OdometryConfig(**{**PERFECT.__dict__, "heading_drift_deg_per_m": 0.5})
    odom = wheel_odometry(_straight(10.0), 0.01, cfg, np.random.default_rng(0))
    assert np.isclose(np.rad2deg(odom[-1, 2]), 5.0)
    assert odom[-1, 1] > 0.3  # a left-drifting heading bends the path to the left


def test_slip_over_counts_translation_only_during_the_event():
    truth = _straight(10.0)
    slips = [(2.0, 3.0, 0.5, 0.0)]
    odom = wheel_odometry(truth, 0.01, PERFECT, np.random.default_rng(0), slips)
    assert np.isclose(odom[-1, 0], 10.5)            # 1 s at 1 m/s counted 1.5 times
    assert np.isclose(odom[150, 0], truth[150, 0])  # before the slip: exact


def test_slip_events_are_seeded_and_spaced():
    cfg = OdometryConfig(slip_per_min=6.0, slip_seconds=1.0)
    a = slip_intervals(600.0, cfg, np.random.default_rng(5))
    b = slip_intervals(600.0, cfg, np.random.default_rng(5))
    assert a == b and 30 <= len(a) <= 95
    starts = np.array([s[0] for s in a])
    ends = np.array([s[1] for s in a])
    assert np.all(starts[1:] >= ends[:-1])


def test_sample_picks_the_step_at_each_stamp():
    poses = _straight(2.0)
    assert np.allclose(sample(poses, 0.01, np.array([0.0, 0.5, 1.0]))[:, 0], [0.0, 0.5, 1.0])


def test_route_needs_two_waypoints():
    with pytest.raises(ValueError):
        follow_waypoints(np.array([[0.0, 0.0]]), MotionConfig())
