"""Kernel-study solver: conventions against GTSAM, the support screen, and the methods on known graphs."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.errors import RsmError
from rsm_graph.graph import Edge, PoseGraph
from rsm_graph.metrics import ate
from rsm_graph.study import groups, solve
from rsm_graph.study.init import spanning_tree_poses
from rsm_graph.study.outliers import inject, parse_specs
from rsm_graph.study.synthetic import square_laps


def assert_poses_close(a, b, atol):
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(a[:, :2], b[:, :2], atol=atol)
    np.testing.assert_allclose(se2.wrap_angle(a[:, 2] - b[:, 2]), 0.0, atol=atol)


@pytest.fixture(scope="module")
def laps():
    graph, truth = square_laps(laps=3, side=10, seed=0)
    return graph, np.array([truth[k] for k in sorted(truth)])


@pytest.fixture(scope="module")
def corrupted(laps):
    return inject(laps[0], parse_specs("random:40,local-group:10", group_size=5, window=20), seed=0)


def test_whitened_residual_equals_twice_the_gtsam_factor_error(laps):
    graph, _ = laps
    rng = np.random.default_rng(0)
    ids, p0 = spanning_tree_poses(graph)
    poses = p0 + rng.normal(0, 0.05, p0.shape)
    bank = solve.FactorBank(graph)
    fg, _ = bank.factor_graph(ids[0], poses[0])
    values = solve.to_values(ids, poses)
    idx = np.arange(len(graph.edges))
    r2 = solve.whitened_residual2(graph, ids, poses, idx)
    gtsam_r2 = np.array([2 * fg.at(k + 1).error(values) for k in idx])  # factor 0 is the prior
    np.testing.assert_allclose(r2, gtsam_r2, rtol=1e-8, atol=1e-10)
    assert_poses_close(solve.values_to_array(values), poses, 1e-12)


def test_spanning_tree_is_dead_reckoning_and_bridges_gaps():
    graph, truth = square_laps(laps=2, side=5, sigma_xy=0.0 + 1e-9, sigma_theta=1e-9)
    ids, p = spanning_tree_poses(graph)
    assert_poses_close(p, np.array([truth[k] for k in ids]), 1e-6)
    # drop the odometry edge 7 → 8: the tree must cross a loop closure instead
    edges = tuple(e for e in graph.edges if (e.i, e.j) != (7, 8))
    ids2, p2 = spanning_tree_poses(PoseGraph({}, edges))
    assert_poses_close(p2, p, 1e-6)
    with pytest.raises(RsmError, match="not connected"):
        spanning_tree_poses(PoseGraph({}, (Edge(0, 1, np.zeros(3), np.eye(3)), Edge(2, 3, np.zeros(3), np.eye(3)))))


def test_support_screen_keeps_runs_rejects_random_and_ignores_drift(laps, corrupted):
    g = corrupted.graph
    lc = np.nonzero(~g.odometry_mask())[0]
    out = corrupted.is_outlier[lc]
    ids, p0 = spanning_tree_poses(g)
    sup = solve.supported(g, lc, 10, (ids, p0))
    assert sup[~out].mean() > 0.95
    random_out = out & (lc < corrupted.n_original + 40)
    assert sup[random_out].mean() < 0.2
    # The cycles are local: bending the dead reckoning by a large heading drift changes nothing.
    bent = p0.copy()
    for k in range(1, len(bent)):
        bent[k] = se2.compose(bent[k - 1], se2.compose(se2.between(p0[k - 1], p0[k]), [0, 0, 0.01]))
    drifted = solve.supported(g, lc, 10, (ids, bent))
    assert (drifted != sup).sum() <= 2


def test_screened_recovers_the_outlier_free_optimum(laps, corrupted):
    graph, truth = laps
    free = solve.solve(graph, solve.parse_method("none"))
    l2 = solve.solve(corrupted.graph, solve.parse_method("none"))
    ours = solve.solve(corrupted.graph, solve.parse_method("screened"))
    real = ~corrupted.is_outlier[ours.lc_index]
    np.testing.assert_array_equal(ours.lc_accepted, real)
    assert ate(ours.poses, truth).rmse == pytest.approx(ate(free.poses, truth).rmse, rel=1e-3)
    assert ate(l2.poses, truth).rmse > 20 * ate(free.poses, truth).rmse  # the outliers do hurt plain L2
    assert ours.iterations > 0 and ours.seconds > 0


def test_gnc_tls_with_chi2_threshold_works_on_small_graph(laps, corrupted):
    graph, truth = laps
    free = ate(solve.solve(graph, solve.parse_method("none")).poses, truth).rmse
    gnc = solve.solve(corrupted.graph, solve.parse_method("gnc-tls"))
    assert ate(gnc.poses, truth).rmse < 1.2 * free
    assert gnc.iterations == -1 and set(np.unique(gnc.lc_weight)) <= {0.0, 1.0}


def test_kernel_weights_follow_gtsam_definitions():
    r2 = np.array([0.0, 0.25, 1.0, 4.0, 100.0])
    w = solve._kernel_weight("cauchy", 1.0, r2)
    np.testing.assert_allclose(w, 1 / (1 + r2))
    w = solve._kernel_weight("huber", 1.345, r2)
    np.testing.assert_allclose(w, np.minimum(1, 1.345 / np.sqrt(np.maximum(r2, 1e-300))))
    np.testing.assert_array_equal(solve._kernel_weight("none", None, r2), 1.0)


@pytest.mark.parametrize("text, expect", [
    ("none", dict(kernel="none")), ("l2", dict(kernel="none")), ("dcs:2.5", dict(kernel="dcs", constant=2.5)),
    ("gm", dict(kernel="geman_mcclure")), ("gnc-tls", dict(gnc="TLS")), ("gnc-gm", dict(gnc="GM")), ("screened-gnc-tls", dict(gnc="TLS", screened=True)),
    ("screened", dict(screened=True, kernel="geman_mcclure")), ("screened-dcs", dict(screened=True, kernel="dcs")),
])
def test_parse_method(text, expect):
    m = solve.parse_method(text)
    for k, v in expect.items():
        assert getattr(m, k) == v
    assert m.label == text


@pytest.mark.parametrize("text, needle", [("bogus", "unknown method"), ("dcs:x", "not a number"),
                                          ("tukey:-1", "must be > 0")])
def test_parse_method_errors(text, needle):
    with pytest.raises(ValueError, match=needle):
        solve.parse_method(text)


def test_chi2_constants():
    from scipy.stats import chi2

    assert chi2.ppf(0.99, 3) == pytest.approx(solve.CHI2_3DOF_99, rel=1e-12)
    assert chi2.ppf(0.999, 3) == pytest.approx(solve.CHI2_3DOF_999, rel=1e-12)
    assert chi2.ppf(0.5, 3) == pytest.approx(solve.CHI2_3DOF_MEDIAN, rel=1e-12)


def test_adjoint_matches_gtsam_and_its_definition():
    import gtsam

    T = np.array([[1.5, -2.0, 0.7], [0.0, 3.0, -2.9]])
    A = se2.adjoint(T)
    xi = np.array([0.1, -0.2, 0.05])
    for k, t in enumerate(T):
        np.testing.assert_allclose(A[k], se2.to_pose2(t).AdjointMap(), atol=1e-12)
        # Exp(Ad(T) ξ) = T Exp(ξ) T⁻¹
        lhs = se2.exp(A[k] @ xi)
        rhs = se2.compose(se2.compose(t, se2.exp(xi)), se2.inverse(t))
        np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_robust_fence_is_scale_free_and_ignores_outliers():
    rng = np.random.default_rng(0)
    r2 = rng.chisquare(3, 5000)
    f = solve.robust_fence2(r2)
    assert 20 < f < 30  # ≈ χ²(3) at 99.998 % for correctly weighted Gaussian inliers
    assert solve.robust_fence2(r2 * 0.01) == pytest.approx(0.01 * f)
    outl = rng.uniform(1e3, 1e5, 2000)  # 29 % outliers: the fence widens but still separates
    fc = solve.robust_fence2(np.concatenate([r2, outl]))
    assert (r2 > fc).sum() == 0 and (outl <= fc).sum() == 0
