"""The Bayes factor of loop-closure groups against aliasing (rsm_graph.study.evidence)."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.graph import Edge, PoseGraph as PoseGraph2D
from rsm_graph.metrics import ate
from rsm_graph.study import solve
from rsm_graph.study.evidence import admitted_groups, chain_covariance, relative_covariance
from rsm_graph.study.groups import loop_closure_groups
from rsm_graph.study.init import spanning_tree_poses
from rsm_graph.study.outliers import inject, parse_specs
from rsm_graph.study.synthetic import square_laps
from rsm_graph.study.verify import VerifyConfig


def _odometry_only(graph):
    return PoseGraph2D(nodes={}, edges=tuple(e for e, o in zip(graph.edges, graph.odometry_mask()) if o))


def test_chain_covariance_matches_sampled_odometry():
    """Cov of the relative pose D(i)⁻¹ D(j) (right perturbation), predicted as Ad(D(j)⁻¹)(G_j − G_i)Ad(·)ᵀ,
    equals the sample covariance of odometry chains drawn from the stated noise (SE(2) conventions)."""
    graph, _ = square_laps(laps=1, side=6, sigma_xy=0.02, sigma_theta=0.02, seed=3)
    odo = _odometry_only(graph)
    ids, dead = spanning_tree_poses(odo)
    ids = np.asarray(ids)
    G = chain_covariance(odo, ids, dead)
    i, j = 2, 17
    predicted = relative_covariance(G, dead, i, j)
    rng = np.random.default_rng(0)
    steps = np.array([e.measurement for e in odo.edges])
    cov = np.linalg.inv(odo.edges[0].information)
    L = np.linalg.cholesky(cov)
    rel = se2.between(dead[[i]], dead[[j]])[0]
    samples = []
    for _ in range(4000):
        p = np.zeros(3)
        for k in range(i, j):
            p = se2.compose(p[None], se2.compose(steps[[k]], se2.exp((L @ rng.normal(size=3))[None])))[0]
        samples.append(se2.log(se2.between(rel[None], p[None]))[0])
    sampled = np.cov(np.array(samples).T)
    np.testing.assert_allclose(predicted, sampled, rtol=0.12, atol=1e-4 * np.abs(predicted).max())


def test_parallel_odometry_edges_are_fused():
    """Two odometry edges over each step, of half the information each, are one step of the full one."""
    graph, _ = square_laps(laps=1, side=6, seed=0)
    odo = _odometry_only(graph)
    halves = tuple(Edge(e.i, e.j, e.measurement, e.information / 2) for e in odo.edges for _ in range(2))
    doubled = PoseGraph2D(nodes={}, edges=halves)
    ids, dead = spanning_tree_poses(odo)
    np.testing.assert_allclose(chain_covariance(doubled, np.asarray(ids), dead),
                               chain_covariance(odo, np.asarray(ids), dead), rtol=1e-9, atol=1e-15)


def test_a_broken_chain_is_not_judged():
    graph, _ = square_laps(laps=1, side=6, seed=0)
    edges = tuple(e for e in graph.edges if (e.i, e.j) != (10, 11))
    broken = PoseGraph2D(nodes={}, edges=edges + (Edge(10, 12, np.array([2.0, 0, 0]), np.eye(3) * 100),))
    ids, dead = spanning_tree_poses(broken)
    assert chain_covariance(broken, np.asarray(ids), dead) is None


def _laps_with_aliasing(seed):
    """(graph with 20 aliasing loop closures in groups of 5, loop-closure indices, dead reckoning (ids,
    poses), group labels, which loop closures are wrong) on three laps of a square."""
    graph, _ = square_laps(laps=3, side=10, seed=seed)
    c = inject(graph, parse_specs("aliasing:20", group_size=5, window=20, spacing=2), seed=seed)
    lc = np.nonzero(~c.graph.odometry_mask())[0]
    ids, dead = spanning_tree_poses(c.graph)
    cfg = VerifyConfig()
    labels = loop_closure_groups(c.graph, lc, cfg.group_radius, (ids, dead), cfg.group_gate)
    return c.graph, lc, (ids, dead), labels, c.is_outlier[lc]


@pytest.mark.parametrize("seed", [0, 1])
def test_true_groups_admitted_aliasing_groups_not(seed):
    graph, lc, (ids, dead), labels, wrong = _laps_with_aliasing(seed)
    admitted = admitted_groups(graph, ids, dead, lc, labels)
    assert admitted[~wrong].all()
    assert not admitted[wrong].any()


def test_graph_without_true_loop_closures_stays_dead_reckoning():
    """Only wrong (aliasing) loop closures: the verified method keeps the odometry's answer."""
    graph, truth = square_laps(laps=3, side=10, seed=0)
    truth = np.array([truth[k] for k in sorted(truth)])
    c = inject(_odometry_only(graph), parse_specs("aliasing:30", group_size=5, window=20, spacing=2), seed=0)
    ids, dead = spanning_tree_poses(c.graph)
    ours = solve.solve(c.graph, solve.parse_method("verified"))
    assert ate(ours.poses, truth).rmse <= 1.1 * ate(dead, truth).rmse
    l2 = solve.solve(c.graph, solve.parse_method("none"))
    assert ate(l2.poses, truth).rmse > 1.5 * ate(dead, truth).rmse  # the wrong groups do bend least squares


@pytest.mark.parametrize("seed", [0, 1])
def test_groups_without_an_accepted_member_are_judged_after_the_others(seed):
    """admitted_tiers: the first verdict is the one without the later groups; the true groups left out of
    ``among`` (e.g. cut off by a χ² stage) are admitted in the second tier, the aliasing groups in neither."""
    from rsm_graph.study.evidence import admitted_tiers

    graph, lc, (ids, dead), labels, wrong = _laps_with_aliasing(seed)
    true_groups = np.unique(labels[~wrong])
    left_out = np.isin(labels, true_groups[::3])       # a third of the true groups has no member in `among`
    among = ~left_out
    first, second = admitted_tiers(graph, ids, dead, lc, labels, among=among, later=True)
    np.testing.assert_array_equal(first, admitted_groups(graph, ids, dead, lc, labels, among=among))
    assert left_out.any() and second[left_out].all() and not second[~left_out].any()
    assert first[~wrong & ~left_out].all()
    assert not (first | second)[wrong].any()
