"""The loop closer's state between searches: re-optimisation after a correcting loop closure, and the
removal of loop closures the optimum rejects (χ² gate, GNC weights)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.graph import PoseGraph
from rsm_graph.backend.loop_closer import LoopCloser
from rsm_graph.backend.loop_closure import LoopClosureConfig, gate_threshold
from rsm_graph.backend.optimize import BackendConfig, OptimizeResult
from rsm_graph.frontend.config import MatchConfig

ODOM = np.diag([0.05 ** 2, 0.05 ** 2, np.radians(1.0) ** 2])
LOOP = np.diag([0.02 ** 2, 0.02 ** 2, np.radians(0.5) ** 2])


def _closer(graph, **lc) -> LoopCloser:
    return LoopCloser(graph, LoopClosureConfig(**lc), MatchConfig(), BackendConfig(), None, 20, 5)


def _square(n_side: int = 5, step: float = 1.0):
    """True poses around a square (back at the start) and odometry that under-turns every corner by 4°,
    so that the chain's estimate of the last keyframe misses the first by a metre or more."""
    truth = [np.zeros(3)]
    for k in range(4 * n_side):
        turn = np.pi / 2 if (k + 1) % n_side == 0 else 0.0
        truth.append(se2.compose(truth[-1], [step, 0.0, turn]))
    truth = np.array(truth)
    g = PoseGraph()
    est = [truth[0]]
    for k in range(len(truth) - 1):
        z = se2.between(truth[k], truth[k + 1])
        if abs(z[2]) > 1.0:
            z = z - [0.0, 0.0, np.radians(4.0)]
        est.append(se2.compose(est[-1], z))
    for k, p in enumerate(est):
        g.add_node(k, p)
    for k in range(len(truth) - 1):
        g.add_edge(k, k + 1, se2.between(est[k], est[k + 1]), ODOM, "odometry")
    travelled = [step * k for k in range(len(truth))]
    return truth, g, est, travelled


@pytest.mark.parametrize("reoptimizer", ["isam2", "lm"])
def test_a_correcting_loop_closure_reoptimises_the_graph_and_moves_the_keyframes(monkeypatch, reoptimizer):
    import rsm_graph.backend.loop_closure as loop_closure
    import rsm_graph.frontend.matcher as matcher

    truth, g, est, travelled = _square()
    last = len(truth) - 1
    z = se2.between(truth[0], truth[last])  # the true loop: back at the start
    drift = se2.between(se2.between(est[0], est[last]), z)
    assert np.hypot(drift[0], drift[1]) > 0.5  # the chain has drifted well beyond reoptimize_xy

    monkeypatch.setattr(loop_closure, "candidates", lambda *a, **k: [0])
    monkeypatch.setattr(matcher, "match_scans", lambda *a, **k: SimpleNamespace(
        pose=z, covariance=LOOP, inlier_ratio=0.95, condition_number=10.0, converged=True, degenerate=False))
    points = np.random.default_rng(0).uniform(-5, 5, size=(200, 2))
    kfs = SimpleNamespace(poses=list(est), travelled=travelled, local_map=lambda indices, frame: points)
    closer = _closer(g, min_travel=5.0, reoptimizer=reoptimizer)
    moved = closer.search(last, kfs)

    assert closer.stats.tried == 1 and closer.stats.accepted == 1 and closer.loops == [(0, last)]
    assert moved is not None and closer.stats.optimizations == 1
    # the graph's nodes are the new optimum, which closes the loop
    np.testing.assert_array_equal(np.array([g.nodes[k] for k in sorted(g.nodes)]), moved)
    closing = se2.between(se2.between(moved[0], moved[last]), z)
    assert np.hypot(closing[0], closing[1]) < 0.05


def test_a_loop_closure_that_agrees_with_the_estimate_does_not_reoptimise(monkeypatch):
    import rsm_graph.backend.loop_closure as loop_closure
    import rsm_graph.frontend.matcher as matcher

    truth, g, est, travelled = _square()
    last = len(truth) - 1
    z = se2.compose(se2.between(est[0], est[last]), [0.05, 0.0, 0.0])  # 5 cm off: below reoptimize_xy
    monkeypatch.setattr(loop_closure, "candidates", lambda *a, **k: [0])
    monkeypatch.setattr(matcher, "match_scans", lambda *a, **k: SimpleNamespace(
        pose=z, covariance=LOOP, inlier_ratio=0.95, condition_number=10.0, converged=True, degenerate=False))
    points = np.random.default_rng(0).uniform(-5, 5, size=(200, 2))
    kfs = SimpleNamespace(poses=list(est), travelled=travelled, local_map=lambda indices, frame: points)
    closer = _closer(g, min_travel=5.0)
    assert closer.search(last, kfs) is None
    assert closer.stats.accepted == 1 and closer.stats.optimizations == 0 and g.count("loop") == 1


def _line_with_loops():
    g = PoseGraph()
    for k in range(11):
        g.add_node(k, [float(k), 0.0, 0.0])
    for k in range(10):
        g.add_edge(k, k + 1, [1.0, 0.0, 0.0], ODOM, "odometry")
    g.add_edge(0, 10, [10.0, 0.0, 0.0], LOOP, "loop")  # agrees with the poses
    g.add_edge(2, 8, [6.0, 0.5, 0.0], LOOP, "loop")  # 0.5 m off: 25 σ
    poses = np.array([g.nodes[k] for k in range(11)])
    return g, poses


def _result(poses, edge_weights=None) -> OptimizeResult:
    return OptimizeResult(tuple(range(len(poses))), poses, "lm", 1, 0.0, 0.0, 0.0, None, edge_weights)


def test_loop_closures_beyond_the_gate_at_the_optimum_are_removed():
    g, poses = _line_with_loops()
    closer = _closer(g)
    assert closer.remove_inconsistent(_result(poses)) == 1
    assert [(e.i, e.j) for e in g.edges if e.kind == "loop"] == [(0, 10)]
    assert g.count("odometry") == 10  # only loop closures are ever removed
    assert closer.kept() == ((0, 10),)


def test_gnc_outlier_weights_remove_loop_closures_and_never_other_edges():
    g, poses = _line_with_loops()
    g.edges = [e for e in g.edges if (e.i, e.j) != (2, 8)]  # only consistent edges left
    weights = np.ones(len(g.edges))
    weights[-1] = 0.1  # GNC judged the (consistent) loop an outlier
    weights[0] = 0.0  # and an odometry edge: not the loop closer's to remove
    closer = _closer(g)
    assert closer.remove_inconsistent(_result(poses, weights)) == 1
    assert g.count("loop") == 0 and g.count("odometry") == 10


def test_the_gate_of_the_removal_is_the_loop_closure_gate():
    g, poses = _line_with_loops()
    bad = next(e for e in g.edges if (e.i, e.j) == (2, 8))
    # move the wrong loop just inside the gate: it stays
    sigma = np.sqrt(LOOP[1, 1])
    inside = np.sqrt(gate_threshold(LoopClosureConfig())) * sigma * 0.99
    g.edges = [e for e in g.edges if e is not bad]
    g.add_edge(2, 8, [6.0, inside, 0.0], LOOP, "loop")
    assert _closer(g).remove_inconsistent(_result(poses)) == 0
    assert g.count("loop") == 2


@pytest.mark.parametrize("enabled, every, keyframe, due", [(True, 3, 6, True), (True, 3, 7, False),
                                                           (False, 3, 6, False)])
def test_searches_are_due_at_every_nth_keyframe(enabled, every, keyframe, due):
    assert _closer(PoseGraph(), enabled=enabled, every=every).due(keyframe) is due
