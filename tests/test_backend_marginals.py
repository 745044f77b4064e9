"""Keyframe marginal covariances: their frame (world axes in the file, body tangent in GTSAM), the lever
arm of heading uncertainty, and their calibration on graphs whose noise is drawn from the edge models."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.backend.marginals import GraphMarginals, keyframe_covariances, nees, to_world
from rsm_graph.backend.optimize import BackendConfig, optimize
from rsm_graph.graph import PoseGraph


def _chain(start, steps, covs):
    g = PoseGraph()
    g.add_node(0, start)
    pose = np.asarray(start, float)
    for k, (step, cov) in enumerate(zip(steps, covs), start=1):
        pose = se2.compose(pose, step)
        g.add_node(k, pose)
        g.add_edge(k - 1, k, step, cov, "odometry")
    return g


def test_world_frame_rotates_the_body_covariance_by_the_heading():
    # facing +y: the edge is uncertain along the robot's x (forward), which is the world's y
    cov = np.diag([0.2 ** 2, 0.01 ** 2, 1e-8])
    g = _chain([0.0, 0.0, np.pi / 2], [[1.0, 0.0, 0.0]], [cov])
    poses = np.array([g.nodes[0], g.nodes[1]])
    body = keyframe_covariances(g, poses, frame="body")[1]
    world = keyframe_covariances(g, poses, frame="world")[1]
    np.testing.assert_allclose(body, cov, rtol=1e-4, atol=1e-10)
    np.testing.assert_allclose(np.diag(world), [0.01 ** 2, 0.2 ** 2, 1e-8], rtol=1e-4, atol=1e-10)
    # the first keyframe is the gauge
    assert np.all(np.abs(keyframe_covariances(g, poses)[0]) < 1e-10)


def test_heading_uncertainty_grows_the_lateral_position_uncertainty_downstream():
    # a pure turn with heading noise σθ, then 2 m straight ahead with tiny noise: the lateral std at the end
    # is 2 σθ (first order), along the world axis perpendicular to the travel direction
    sth = np.radians(2.0)
    tiny = np.diag([1e-8, 1e-8, 1e-10])
    g = _chain(np.zeros(3), [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]], [np.diag([1e-8, 1e-8, sth ** 2]), tiny])
    poses = np.array([g.nodes[k] for k in range(3)])
    world = keyframe_covariances(g, poses)[2]
    assert world[1, 1] == pytest.approx((2.0 * sth) ** 2, rel=1e-3)
    assert world[0, 0] < 1e-6
    assert world[1, 2] == pytest.approx(2.0 * sth ** 2, rel=1e-3)  # the heading and lateral errors go together


def test_to_world_is_a_rotation_of_the_position_block():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 3, 3))
    body = a @ np.transpose(a, (0, 2, 1))
    poses = rng.uniform(-3, 3, size=(5, 3))
    world = to_world(body, poses)
    for b, w, p in zip(body, world, poses):
        r = se2.rot(p[2])
        np.testing.assert_allclose(w[:2, :2], r @ b[:2, :2] @ r.T, atol=1e-12)
        np.testing.assert_allclose(w[:2, 2], r @ b[:2, 2], atol=1e-12)
        assert w[2, 2] == pytest.approx(b[2, 2])


def _square_truth(n_side=6):
    truth = [np.zeros(3)]
    for k in range(4 * n_side - 1):
        turn = np.pi / 2 if (k + 1) % n_side == 0 else 0.0
        truth.append(se2.compose(truth[-1], [1.0, 0.0, turn]))
    return np.array(truth)


def test_marginals_are_calibrated_when_the_noise_follows_the_edge_models():
    """Measurements drawn from the edges' own covariances (odometry chain + two loop closures): the NEES of
    the optimised poses against the truth averages 3 (χ²(3)) over many draws."""
    rng = np.random.default_rng(7)
    truth = _square_truth()
    n = len(truth)
    odo = np.diag([0.03 ** 2, 0.02 ** 2, np.radians(1.5) ** 2])
    loop = np.diag([0.05 ** 2, 0.05 ** 2, np.radians(1.0) ** 2])
    pairs = [(k, k + 1, odo, "odometry") for k in range(n - 1)] + [(0, n - 1, loop, "loop"), (3, 15, loop, "loop")]
    values, raw, std, lev = [], [], [], []
    for _ in range(40):
        g = PoseGraph()
        for k, p in enumerate(truth):
            g.add_node(k, p)
        for i, j, cov, kind in pairs:
            z = se2.compose(se2.between(truth[i], truth[j]), se2.exp(rng.multivariate_normal(np.zeros(3), cov)))
            g.add_edge(i, j, z, cov, kind)
        res = optimize(g, BackendConfig(kernel="none"))
        m = GraphMarginals(g, res.poses)
        body = m.covariances("body")
        values.append(nees(res.poses[1:], truth[1:], body[1:]))
        for n in range(len(g.edges)):
            c, h, s = m.residual(n + 1)
            raw.append(c)
            lev.append(h)
            std.append(s)
    values = np.concatenate(values)
    # 40 x 23 χ²(3) values, correlated within a draw: the mean of 40 independent draws' means is 3 ± ~0.15
    assert 2.5 < values.mean() < 3.5, values.mean()
    # the edges' residuals: against their own covariance smaller by the leverage (E = 3 − leverage), and
    # standardised by the residual covariance χ²(3) again
    raw, std, lev = np.array(raw), np.array(std, dtype=float), np.array(lev)
    assert np.mean(raw) == pytest.approx(3.0 - np.mean(lev), abs=0.3)
    assert np.mean(lev) > 0.5  # a chain's edges explain much of their own residual
    assert 2.7 < np.mean(std) < 3.3, np.mean(std)


def test_clique_joints_equal_gtsams_marginals_on_a_graph_with_loops():
    """Every node's covariance and every edge's joint covariance, recovered clique by clique from the Bayes
    tree, are GTSAM's own ``marginalCovariance`` / ``jointMarginalCovariance`` (a chain with 25 random loop
    closures, so that the tree has deep branches and wide separators)."""
    import gtsam

    rng = np.random.default_rng(3)
    n = 80
    steps = [[1.0, 0.0, 0.3 * np.sin(0.2 * k)] for k in range(n - 1)]
    g = _chain(np.zeros(3), steps, [np.diag([0.03 ** 2, 0.02 ** 2, 0.01 ** 2])] * (n - 1))
    for _ in range(25):
        i, j = sorted(int(x) for x in rng.choice(n, 2, replace=False))
        z = se2.compose(se2.between(g.nodes[i], g.nodes[j]), rng.normal(0, [0.05, 0.05, 0.02]))
        g.add_edge(i, j, z, np.diag([0.05 ** 2, 0.05 ** 2, 0.02 ** 2]), "loop")
    res = optimize(g, BackendConfig(kernel="none"))
    m = GraphMarginals(g, res.poses)
    ref = gtsam.Marginals(m.fg, m.values)
    body = m.covariances("body")
    for k in range(n):
        want = ref.marginalCovariance(k)
        np.testing.assert_allclose(body[k], want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    for e in g.edges:
        j = ref.jointMarginalCovariance(gtsam.KeyVector([e.i, e.j]))
        want = np.block([[j.at(e.i, e.i), j.at(e.i, e.j)], [j.at(e.j, e.i), j.at(e.j, e.j)]])
        np.testing.assert_allclose(m.joint(e.i, e.j), want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
