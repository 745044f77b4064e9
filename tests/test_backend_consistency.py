"""Torn intervals: where the optimum gives up both the scan match and the odometry of a keyframe interval."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph.backend.consistency import torn_intervals
from rsm_graph.backend.graph import PoseGraph
from rsm_graph.backend.loop_closure import LoopClosureConfig, gate_threshold
from rsm_graph.backend.optimize import BackendConfig, optimize

MATCH = np.diag([0.01 ** 2, 0.01 ** 2, np.radians(0.1) ** 2])
ODOM = np.diag([0.05 ** 2, 0.05 ** 2, np.radians(1.0) ** 2])
LOOP = np.diag([0.02 ** 2, 0.02 ** 2, np.radians(0.5) ** 2])
GATE = gate_threshold(LoopClosureConfig())


def corridor(wrong_by: float, drop_match_at: int | None = None) -> PoseGraph:
    """21 keyframes 0.5 m apart on a line; three true loop closures near the start and three that agree
    with each other but claim the far end is ``wrong_by`` metres farther away."""
    g = PoseGraph()
    for k in range(21):
        g.add_node(k, [0.5 * k, 0.0, 0.0])
    for k in range(20):
        if k != drop_match_at:
            g.add_edge(k, k + 1, [0.5, 0.0, 0.0], MATCH, "match")
        g.add_edge(k, k + 1, [0.5, 0.0, 0.0], ODOM, "odometry")
    for a, b in [(0, 8), (1, 9), (2, 10)]:
        g.add_edge(a, b, [0.5 * (b - a), 0.0, 0.0], LOOP, "loop")
    for a, b in [(9, 17), (10, 18), (11, 19)]:
        g.add_edge(a, b, [0.5 * (b - a) + wrong_by, 0.0, 0.0], LOOP, "loop")
    return g


def test_consistent_graph_has_no_torn_interval():
    g = corridor(0.0)
    res = optimize(g, BackendConfig())
    assert torn_intervals(g, res.keys, res.poses, GATE) == []


def test_conflicting_loop_closures_tear_the_intervals_between_them():
    g = corridor(2.0)
    res = optimize(g, BackendConfig())
    torn = torn_intervals(g, res.keys, res.poses, GATE)
    # the intervals covered by the wrong loops but not by the true ones stretch to take the 2 m
    assert [(t.i, t.j) for t in torn] == [(k, k + 1) for k in range(11, 17)]
    assert sum(t.translation_m for t in torn) == pytest.approx(2.0, abs=0.01)
    assert all(t.chi2["match"] > GATE and t.chi2["odometry"] > GATE for t in torn)
    assert all(t.rotation_deg < 1e-6 for t in torn)


def test_interval_bridged_by_odometry_alone_is_not_torn():
    # a dropped match leaves the odometry as the fallback, which loop closures may rightly override
    g = corridor(2.0, drop_match_at=13)
    res = optimize(g, BackendConfig())
    # the conflict goes where it is cheapest: the interval without a match takes all 2 m
    assert res.poses[14, 0] - res.poses[13, 0] == pytest.approx(2.5, abs=0.02)
    assert torn_intervals(g, res.keys, res.poses, GATE) == []


def test_a_rotation_tear_is_measured_in_degrees():
    g = PoseGraph()
    for k in range(3):
        g.add_node(k, [k, 0.0, 0.0])
    for k in range(2):
        g.add_edge(k, k + 1, [1.0, 0.0, 0.0], MATCH, "match")
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, np.radians(10.0)]])
    (t,) = torn_intervals(g, [0, 1, 2], poses, GATE)
    assert (t.i, t.j) == (1, 2) and t.rotation_deg == pytest.approx(10.0) and t.translation_m < 1e-9
