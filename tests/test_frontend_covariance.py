"""Covariance: order checked through a real GTSAM factor, calibration, degeneracy and weak direction."""
import gtsam
import numpy as np
import pytest

from rsm_graph import MatchConfig, match_scans, se2
from rsm_graph.frontend.covariance import beam_order, conditioning, inflation_factor, safe_inverse
from rsm_graph.sim.scenes import scene_pair


def _corridor_along_x():
    """Two long parallel walls along x, observed from the middle: x is unobservable."""
    rng = np.random.default_rng(0)
    xs = np.linspace(-20, 20, 400)
    walls = np.r_[np.c_[xs, np.full(400, -1.0)], np.c_[xs, np.full(400, 1.0)]]
    target = walls + rng.normal(0, 0.01, walls.shape)
    true = np.array([0.3, 0.05, 0.02])
    source = se2.transform_points(se2.inverse(true), walls + rng.normal(0, 0.01, walls.shape))
    return source, target, true


def test_covariance_order_through_a_gtsam_between_factor():
    source, target, true = _corridor_along_x()
    r = match_scans(source, target, true)
    cov = r.covariance
    # the corridor is along x: the x variance must dominate, as GTSAM reads it (x, y, θ)
    assert cov[0, 0] > 100 * cov[1, 1]
    model = gtsam.noiseModel.Gaussian.Covariance(cov)
    pose = gtsam.Pose2(*r.pose)
    factor = gtsam.BetweenFactorPose2(0, 1, pose, model)
    for axis in range(3):
        delta = np.zeros(3)
        delta[axis] = 1e-3
        values = gtsam.Values()
        values.insert(0, gtsam.Pose2())
        values.insert(1, pose.retract(delta))
        expected = 0.5 * delta @ np.linalg.solve(cov, delta)
        assert factor.error(values) == pytest.approx(expected, rel=1e-6)
    # a perturbation along x whitens like 1/sigma_x for a diagonal covariance in the same order
    sig = np.array([0.5, 0.02, 0.003])
    factor = gtsam.BetweenFactorPose2(0, 1, gtsam.Pose2(), gtsam.noiseModel.Gaussian.Covariance(np.diag(sig ** 2)))
    values = gtsam.Values()
    values.insert(0, gtsam.Pose2())
    values.insert(1, gtsam.Pose2(0.1, 0.0, 0.0))
    np.testing.assert_allclose(factor.whitenedError(values), [0.1 / sig[0], 0, 0], atol=1e-9)


def test_corridor_is_degenerate_along_its_axis_and_a_room_is_not():
    source, target, true = _corridor_along_x()
    r = match_scans(source, target, true)
    assert r.degenerate
    assert abs(r.weak_direction[0]) > 0.99
    assert np.isclose(np.linalg.norm(r.weak_direction), 1.0)
    assert np.isfinite(r.pose_vector()).all() and np.isfinite(r.covariance).all()
    pair = scene_pair("room", 8, 0.0)
    room = match_scans(pair.source, pair.target, pair.true_pose)
    assert not room.degenerate and room.weak_direction is None
    assert room.condition_number < MatchConfig().degeneracy_condition


def test_simulated_corridor_weak_direction_follows_the_corridor():
    pair = scene_pair("corridor", 4, 0.0)
    r = match_scans(pair.source, pair.target, pair.true_pose)
    assert r.degenerate
    assert abs(r.weak_direction[:2] @ pair.axis) > 0.95


def test_safe_inverse_is_finite_for_a_singular_hessian():
    h = np.diag([4.0, 0.0, 1.0])
    inv = safe_inverse(h)
    assert np.isfinite(inv).all()
    assert inv[1, 1] > 1e6 * inv[0, 0]
    np.testing.assert_allclose(inv[0, 0], 0.25)


def test_conditioning_balances_rotation_by_the_length_scale():
    h = np.diag([1.0, 1.0, 100.0])   # θ information of points at 10 m: balanced it equals x and y
    cond, degenerate, weak = conditioning(h, 10.0, 25.0)
    assert cond == pytest.approx(1.0) and not degenerate and weak is None
    cond, degenerate, weak = conditioning(np.diag([1.0, 1e-4, 100.0]), 10.0, 25.0)
    assert degenerate and abs(weak[1]) == pytest.approx(1.0)


def test_inflation_factor_is_one_for_independent_and_large_for_correlated_residuals():
    rng = np.random.default_rng(3)
    n = 4000
    jac = rng.normal(size=(n, 3))
    point = np.arange(n)
    w = np.ones(n)
    h_inv = np.linalg.inv(jac.T @ jac)
    r = rng.normal(0, 0.01, n)
    assert inflation_factor(jac, r, w, point, h_inv, 1e-4, 8) == pytest.approx(1.0, abs=0.15)
    # residuals shared by blocks of 8 consecutive points (the same error seen by neighbouring beams)
    r_corr = np.repeat(rng.normal(0, 0.01, n // 8), 8)
    jac_corr = np.repeat(rng.normal(size=(n // 8, 3)), 8, axis=0) + 0.01 * rng.normal(size=(n, 3))
    h_inv = np.linalg.inv(jac_corr.T @ jac_corr)
    f = inflation_factor(jac_corr, r_corr, w, point, h_inv, 1e-4, 8)
    assert f == pytest.approx(8.0, rel=0.2)


def test_raw_and_calibrated_covariances_share_their_shape():
    pair = scene_pair("room", 9, 0.0)
    raw = match_scans(pair.source, pair.target, pair.true_pose, MatchConfig(covariance="raw"))
    cal = match_scans(pair.source, pair.target, pair.true_pose)
    ratio = cal.covariance / raw.covariance
    assert np.all(ratio >= 1.0 - 1e-9)
    np.testing.assert_allclose(ratio, ratio[0, 0], rtol=1e-9)


def test_noise_free_data_never_gives_a_zero_covariance():
    line = np.c_[np.linspace(0, 10, 200), np.zeros(200)]
    r = match_scans(line, line, (0.3, 0.0, 0.0))
    assert r.degenerate and abs(r.weak_direction[0]) > 0.99
    vals = np.linalg.eigvalsh(r.covariance)
    assert vals.min() > 0 and np.isfinite(vals).all()
    assert r.covariance[0, 0] > 1e3 * r.covariance[1, 1]   # the unobservable x stays loose
    gtsam.noiseModel.Gaussian.Covariance(r.covariance)      # usable as a GTSAM noise model


def test_bread_factor_is_the_ratio_of_irls_to_m_estimator_curvature():
    from rsm_graph.frontend import kernels
    from rsm_graph.frontend.covariance import bread_factor

    s = np.random.default_rng(5).normal(size=200_000)
    assert bread_factor(kernels.weight("l2", s, 1.0), kernels.dpsi("l2", s, 1.0)) == 1.0
    c = kernels.DEFAULT_K["cauchy"]
    kappa = bread_factor(kernels.weight("cauchy", s, c), kernels.dpsi("cauchy", s, c))
    # E[w] / E[psi'] under a standard normal, by quadrature
    x = np.linspace(-12, 12, 200_001)
    pdf = np.exp(-0.5 * x * x) / np.sqrt(2 * np.pi)
    u2 = (x / c) ** 2
    expected = np.trapezoid(pdf / (1 + u2), x) / np.trapezoid(pdf * (1 - u2) / (1 + u2) ** 2, x)
    assert kappa == pytest.approx(expected, rel=5e-3)
    assert kappa > 1.1   # the IRLS Hessian alone would be over-confident by kappa^2 in variance
    # a cost that rejects nearly everything: capped, never negative or infinite
    assert bread_factor(np.full(10, 0.01), np.full(10, -0.5)) == 10.0


def test_beam_order_ranks_points_by_bearing_about_the_sensor():
    pts = np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.1], [1.0, -1.0]])
    assert beam_order(pts).tolist() == [2, 1, 3, 0]  # bearings 90°, 0°, 174°, -45°


def test_calibration_sees_correlated_beam_errors_whatever_the_point_order():
    # a range error that varies slowly with the bearing (neighbouring beams see the same error): the block
    # sandwich must inflate the covariance however the points are stored (a voxel grid returns them in
    # cell order, not in beam order)
    pair = scene_pair("room", 9, 0.0)
    bearing = np.arctan2(pair.source[:, 1], pair.source[:, 0])
    bumpy = pair.source * (1.0 + 0.004 * np.sin(12 * bearing))[:, None]
    shuffled = bumpy[np.random.default_rng(1).permutation(len(bumpy))]
    raw = match_scans(bumpy, pair.target, pair.true_pose, MatchConfig(covariance="raw")).covariance[0, 0]
    in_order = match_scans(bumpy, pair.target, pair.true_pose).covariance[0, 0] / raw
    mixed = match_scans(shuffled, pair.target, pair.true_pose).covariance[0, 0] / raw
    assert in_order > 2.0
    assert mixed == pytest.approx(in_order, rel=0.1)
