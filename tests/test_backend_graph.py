"""Pose-graph back end: factor conventions, edge policy, optimisers, failure modes."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.backend.edge_policy import EdgePolicyConfig, decide
from rsm_graph.backend.graph import to_gtsam, whitened_chi2
from rsm_graph.graph import PoseGraph
from rsm_graph.backend.optimize import BackendConfig, BackendError, optimize

COV = np.diag([0.01 ** 2, 0.01 ** 2, np.radians(0.5) ** 2])


def _square_loop(n_side=5, step=1.0):
    """Ground-truth poses around a square (4 * n_side poses)."""
    truth = [np.zeros(3)]
    for k in range(4 * n_side):
        turn = np.pi / 2 if (k + 1) % n_side == 0 else 0.0
        truth.append(se2.compose(truth[-1], [step, 0.0, turn]))
    truth = np.array(truth[:-1])
    return truth


def test_between_factor_uses_target_T_source_with_target_first():
    # a match of source scan j against target scan i returns i_T_j: BetweenFactorPose2(i, j, i_T_j)
    import gtsam

    w_T_i = np.array([1.0, 2.0, 0.3])
    i_T_j = np.array([0.5, -0.2, 0.4])
    g = PoseGraph()
    g.add_node(0, w_T_i)
    g.add_node(1, [0.0, 0.0, 0.0])  # deliberately wrong start
    g.add_edge(0, 1, i_T_j, COV, "match")
    res = optimize(g, BackendConfig(kernel="none"))
    np.testing.assert_allclose(res.poses[1], se2.compose(w_T_i, i_T_j), atol=1e-6)
    # and the factor's error is zero exactly at that pose
    fg, values, kinds = to_gtsam(g)
    values.update(1, gtsam.Pose2(*se2.compose(w_T_i, i_T_j)))
    assert fg.error(values) < 1e-12
    assert kinds == ["prior", "match"]


def test_covariance_order_is_x_y_theta_in_the_factor():
    # perturbing the node along x whitens with sigma_x, along theta with sigma_theta
    cov = np.diag([0.1 ** 2, 0.2 ** 2, 0.05 ** 2])
    g = PoseGraph()
    g.add_node(0, [0, 0, 0])
    g.add_node(1, [1, 0, 0])
    e = g.add_edge(0, 1, [1, 0, 0], cov, "match")
    assert whitened_chi2(e, [0, 0, 0], [1.1, 0, 0]) == pytest.approx(1.0, rel=1e-9)
    assert whitened_chi2(e, [0, 0, 0], [1.0, 0.2, 0]) == pytest.approx(1.0, rel=1e-9)
    assert whitened_chi2(e, [0, 0, 0], [1.0, 0, 0.05]) == pytest.approx(1.0, rel=1e-6)
    fg, values, _ = to_gtsam(g)
    import gtsam

    values.update(1, gtsam.Pose2(1.1, 0, 0))
    assert fg.error(values) == pytest.approx(0.5, rel=1e-6)  # GTSAM error is ½χ²


def _loop_graph(outlier=False):
    truth = _square_loop()
    rng = np.random.default_rng(0)
    g = PoseGraph()
    est = truth[0]
    g.add_node(0, est)
    for k in range(1, len(truth)):
        meas = se2.between(truth[k - 1], truth[k]) + rng.normal(0, [0.01, 0.01, 0.005])
        est = se2.compose(est, meas + [0.0, 0.0, 0.02])  # a heading bias makes the chain drift
        g.add_node(k, est)
        g.add_edge(k - 1, k, meas, COV, "match")
    n = len(truth)
    g.add_edge(0, n - 1, se2.between(truth[0], truth[n - 1]), COV, "loop")
    g.add_edge(2, 12, se2.between(truth[2], truth[12]), COV, "loop")
    if outlier:
        g.add_edge(5, 15, [3.0, -2.0, 1.0], COV, "loop")
    return g, truth


@pytest.mark.parametrize("optimizer", ["lm", "isam2", "gnc_tls", "gnc_gm"])
def test_optimizers_close_the_loop(optimizer):
    g, truth = _loop_graph()
    res = optimize(g, BackendConfig(optimizer=optimizer, kernel="none"))
    start_err = np.abs(np.array([g.nodes[k] for k in res.keys]) - truth)[:, :2].max()
    err = np.abs(res.poses - truth)[:, :2].max()
    assert start_err > 0.3
    assert err < 0.05, err
    assert res.final_error < res.initial_error


def test_robust_kernel_and_gnc_reject_a_wrong_loop_closure_that_breaks_l2():
    # the graph starts consistent with the inliers, so the outlier is ~300 sigmas off from the start
    g, truth = _loop_graph(outlier=True)
    l2 = np.abs(optimize(g, BackendConfig(kernel="none")).poses - truth)[:, :2].max()
    robust = np.abs(optimize(g, BackendConfig()).poses - truth)[:, :2].max()  # default: graduated GM
    gnc = optimize(g, BackendConfig(optimizer="gnc_tls"))
    assert l2 > 0.3
    assert robust < 0.1
    assert np.abs(gnc.poses - truth)[:, :2].max() < 0.05
    kinds = ["prior"] + [e.kind for e in g.edges]
    assert gnc.factor_weights[len(kinds) - 1] < 0.1  # the outlier (last edge) got weight ~0
    assert np.all(gnc.factor_weights[:-1] > 0.9)


def test_underconstrained_graph_is_a_clear_error():
    g = PoseGraph()
    g.add_node(0, [0, 0, 0])
    g.add_node(1, [1, 0, 0])
    g.add_node(2, [2, 0, 0])
    g.add_node(3, [3, 0, 0])
    g.add_edge(0, 1, [1, 0, 0], COV, "match")
    g.add_edge(2, 3, [1, 0, 0], COV, "match")  # nodes 2-3 float free of the anchored part
    with pytest.raises(BackendError, match="under-constrained"):
        optimize(g, BackendConfig(optimizer="isam2"))


def test_graph_rejects_non_finite_edges():
    g = PoseGraph()
    g.add_node(0, [0, 0, 0])
    g.add_node(1, [1, 0, 0])
    with pytest.raises(ValueError, match="non-finite"):
        g.add_edge(0, 1, [np.nan, 0, 0], COV, "match")
    with pytest.raises(ValueError, match="non-finite"):
        g.add_node(2, [np.inf, 0, 0])


# ---- edge policy ---------------------------------------------------------------------------------

def test_policy_drops_non_finite_even_when_disabled():
    off = EdgePolicyConfig(enabled=False)
    assert decide([np.nan, 0, 0], COV, 0.9, False, None, True, off).action == "drop"
    assert decide([0, 0, 0], np.full((3, 3), np.inf), 0.9, False, None, True, off).action == "drop"
    assert decide([0, 0, 0], -COV, 0.9, False, None, True, off).action == "drop"
    kept = decide([0, 0, 0], COV, 0.1, True, [1, 0, 0], False, off)
    assert kept.action == "keep" and np.allclose(kept.covariance, COV)


def test_policy_low_inlier_drop_or_inflate():
    cfg = EdgePolicyConfig(min_inlier_ratio=0.5)
    assert decide([0, 0, 0], COV, 0.3, False, None, True, cfg).action == "drop"
    assert decide([0, 0, 0], COV, 0.9, False, None, False, cfg).action == "drop"
    infl = decide([0, 0, 0], COV, 0.3, False, None, True,
                  EdgePolicyConfig(low_inlier_action="inflate", inflate_factor=10))
    assert infl.action == "inflate" and np.allclose(infl.covariance, 10 * COV)
    assert decide([0, 0, 0], COV, 0.9, False, None, True, cfg).action == "keep"


def test_degenerate_inflation_only_along_weak_direction():
    d = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    out = decide([0, 0, 0], COV, 0.9, True, d, True, EdgePolicyConfig(degenerate_sigma=2.0))
    assert out.action == "degenerate"
    assert d @ out.covariance @ d == pytest.approx(d @ COV @ d + 4.0)
    across = np.array([-np.sin(0.3), np.cos(0.3), 0.0])
    assert across @ out.covariance @ across == pytest.approx(across @ COV @ across)
    assert out.covariance[2, 2] == pytest.approx(COV[2, 2])


def test_degenerate_match_lets_odometry_fill_the_weak_direction():
    # corridor along x: the match says 1.0 m but cannot see x; odometry says 1.3 m
    g = PoseGraph()
    g.add_node(0, [0, 0, 0])
    g.add_node(1, [1.0, 0, 0])
    dec = decide([1.0, 0.0, 0.0], COV, 0.9, True, [1, 0, 0], True, EdgePolicyConfig())
    g.add_edge(0, 1, [1.0, 0.0, 0.0], dec.covariance, "match")
    g.add_edge(0, 1, [1.3, 0.05, 0.0], np.diag([0.05 ** 2, 0.05 ** 2, 0.01 ** 2]), "odometry")
    p = optimize(g, BackendConfig(kernel="none")).poses[1]
    assert p[0] == pytest.approx(1.3, abs=0.01)  # x from odometry
    assert abs(p[1]) < 0.005  # y still from the (confident) match


def test_graduated_kernel_closes_a_loop_that_starts_far_outside_the_kernel():
    # strong heading drift: the loop edges start hundreds of sigmas off, where GM gives them ~no weight
    truth = _square_loop(n_side=10)
    g = PoseGraph()
    est = truth[0]
    g.add_node(0, est)
    odo_cov = np.diag([0.05 ** 2, 0.05 ** 2, np.radians(3.0) ** 2])
    for k in range(1, len(truth)):
        meas = se2.between(truth[k - 1], truth[k])
        est = se2.compose(est, meas + [0.0, 0.0, 0.05])
        g.add_node(k, est)
        g.add_edge(k - 1, k, meas + [0.0, 0.0, 0.01], odo_cov, "odometry")
    for a, b in [(0, len(truth) - 1), (5, 35), (10, 30)]:
        g.add_edge(a, b, se2.between(truth[a], truth[b]), COV, "loop")
    cfg = dict(kernel="geman_mcclure", robust_edges=("loop",))
    stalled = np.abs(optimize(g, BackendConfig(graduated=False, **cfg)).poses - truth)[:, :2].max()
    closed = np.abs(optimize(g, BackendConfig(graduated=True, **cfg)).poses - truth)[:, :2].max()
    assert closed < 0.3 < stalled, (closed, stalled)


def test_initial_values_replace_the_node_poses_as_the_starting_point():
    g, truth = _loop_graph()
    nodes_before = {k: p.copy() for k, p in g.nodes.items()}
    cfg = BackendConfig(kernel="none", max_iterations=1)
    solved = optimize(g, BackendConfig(kernel="none"))
    # one iteration from the drifted nodes is not yet at the optimum; from the optimum it stays there
    cold = optimize(g, cfg)
    warm = optimize(g, cfg, solved.poses)
    assert np.abs(cold.poses - solved.poses).max() > 1e-3
    np.testing.assert_allclose(warm.poses, solved.poses, atol=1e-6)
    assert warm.initial_error < cold.initial_error
    for k, p in nodes_before.items():  # the graph's own initial estimate is untouched
        np.testing.assert_array_equal(g.nodes[k], p)


def test_absolute_error_tolerance_stops_once_an_iteration_gains_less_than_it():
    g, _ = _loop_graph(outlier=True)
    once = optimize(g, BackendConfig(absolute_error_tol=1e9))  # every decrease is below it: one iteration
    full = optimize(g, BackendConfig(absolute_error_tol=1e-12))  # then only the relative tolerance stops
    assert once.iterations == 1 < full.iterations
    assert full.final_error <= once.final_error
