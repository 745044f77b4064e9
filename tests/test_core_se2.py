"""SE(2) conventions pinned against GTSAM's Pose2, which the back end consumes directly."""
import gtsam
import numpy as np
import pytest

from rsm_graph import se2

RNG = np.random.default_rng(7)


def random_poses(n):
    return np.column_stack([RNG.uniform(-5, 5, n), RNG.uniform(-5, 5, n), RNG.uniform(-np.pi, np.pi, n)])


def test_compose_inverse_between_match_gtsam():
    for a, b in zip(random_poses(20), random_poses(20)):
        ga, gb = se2.to_pose2(a), se2.to_pose2(b)
        np.testing.assert_allclose(se2.compose(a, b), se2.from_pose2(ga.compose(gb)), atol=1e-12)
        np.testing.assert_allclose(se2.inverse(a), se2.from_pose2(ga.inverse()), atol=1e-12)
        np.testing.assert_allclose(se2.between(a, b), se2.from_pose2(ga.between(gb)), atol=1e-12)


def test_transform_points_is_the_child_to_parent_map():
    pose = np.array([1.0, -2.0, np.pi / 2])
    # a point 1 m ahead of the child frame lies 1 m along the parent's +y from (1, -2)
    np.testing.assert_allclose(se2.transform_points(pose, [[1.0, 0.0]]), [[1.0, -1.0]], atol=1e-12)
    g = se2.to_pose2(pose)
    p = np.array([0.3, 0.7])
    np.testing.assert_allclose(se2.transform_points(pose, p[None])[0], g.transformFrom(p), atol=1e-12)


def test_exp_log_match_gtsam_and_round_trip():
    for xi in RNG.normal(size=(30, 3)) * [2, 2, 1.2]:
        np.testing.assert_allclose(se2.exp(xi), se2.from_pose2(gtsam.Pose2.Expmap(xi)), atol=1e-10)
        p = se2.exp(xi)
        np.testing.assert_allclose(se2.log(p), gtsam.Pose2.Logmap(se2.to_pose2(p)), atol=1e-9)
    tiny = np.array([1e-3, -2e-3, 1e-12])
    np.testing.assert_allclose(se2.log(se2.exp(tiny)), tiny, atol=1e-15)


def test_right_increment_is_gtsam_retract():
    t = np.array([0.5, 1.0, 2.8])
    xi = np.array([0.1, -0.2, 0.9])
    expected = se2.from_pose2(se2.to_pose2(t).retract(xi))
    np.testing.assert_allclose(se2.compose(t, se2.exp(xi)), expected, atol=1e-12)


@pytest.mark.parametrize("a,expected", [(np.pi, np.pi), (-np.pi, np.pi), (3 * np.pi, np.pi),
                                        (2 * np.pi + 0.1, 0.1), (-0.1, -0.1)])
def test_wrap_angle(a, expected):
    assert se2.wrap_angle(a) == pytest.approx(expected)
    assert np.all(np.abs(se2.wrap_angle(np.array([a, a]))) <= np.pi)


def test_angle_sum_across_pi_wraps():
    a = np.array([0, 0, 3.0])
    b = np.array([0, 0, 0.5])
    assert se2.compose(a, b)[2] == pytest.approx(3.5 - 2 * np.pi)


def test_interpolate_endpoints_and_midpoint():
    a, b = np.array([0.0, 0.0, 3.0]), np.array([1.0, 1.0, -3.0])  # the short way round crosses π
    np.testing.assert_allclose(se2.interpolate(a, b, 0.0), a, atol=1e-12)
    np.testing.assert_allclose(se2.interpolate(a, b, 1.0), b, atol=1e-12)
    mid = se2.interpolate(a, b, 0.5)
    assert abs(se2.wrap_angle(mid[2] - np.pi)) < 1e-9


def test_vectorised_matches_single():
    a, b = random_poses(10), random_poses(10)
    stacked = se2.compose(a, b)
    for i in range(10):
        np.testing.assert_allclose(stacked[i], se2.compose(a[i], b[i]), atol=1e-12)


def test_single_pose_fast_paths_match_the_vectorised_ones():
    for a, b, xi in zip(random_poses(20), random_poses(20), RNG.normal(size=(20, 3)) * [1, 1, 2]):
        np.testing.assert_allclose(se2.retract_one(a, xi), se2.compose(a, se2.exp(xi)), atol=1e-12)
        np.testing.assert_allclose(se2.log_between_one(a, b), se2.log(se2.between(a, b)), atol=1e-9)
        for alpha in (0.0, 0.3, 1.0):
            np.testing.assert_allclose(se2.interpolate_one(a, b, alpha), se2.interpolate(a, b, alpha), atol=1e-9)
    np.testing.assert_allclose(se2.retract_one([1.0, 2.0, 0.5], [0.1, 0.0, 1e-12]),
                               se2.compose([1.0, 2.0, 0.5], [0.1, 0.0, 1e-12]), atol=1e-12)


def test_single_pose_paths_equal_the_stacked_arithmetic_bit_for_bit():
    # compose / inverse / between / log / wrap_angle take a shortcut for one pose or one angle; a row of a stack
    # goes through the vectorised code, and both must give the same bits (the pipeline's outputs do
    # not depend on which path a pose took), also at the wrap-around ±π
    rng = np.random.default_rng(7)
    a = rng.normal(0.0, [5.0, 5.0, 3.0], (400, 3))
    b = rng.normal(0.0, [5.0, 5.0, 3.0], (400, 3))
    a[:50, 2], b[:50, 2] = np.pi, 0.0
    b[50:100, 2] = -a[50:100, 2] - np.pi
    a[100:110, 2] = rng.normal(0.0, 1e-10, 10)   # log's small-angle branch
    stacked = (se2.compose(a, b), se2.between(a, b), se2.inverse(a), se2.wrap_angle(a[:, 2] + b[:, 2]),
               se2.log(a))
    for n in range(len(a)):
        assert np.array_equal(se2.compose(a[n], b[n]), stacked[0][n])
        assert np.array_equal(se2.between(a[n], b[n]), stacked[1][n])
        assert np.array_equal(se2.inverse(a[n]), stacked[2][n])
        assert np.array_equal(se2.log(a[n]), stacked[4][n])
        w = se2.wrap_angle(a[n, 2] + b[n, 2])
        assert w == stacked[3][n] and -np.pi < w <= np.pi
    assert se2.wrap_angle(-np.pi) == np.pi and se2.wrap_angle(3 * np.pi) == np.pi
