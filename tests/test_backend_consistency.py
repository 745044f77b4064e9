"""Torn intervals: where the optimum gives up both the scan match and the odometry of a keyframe interval."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph.backend.consistency import torn_intervals
from rsm_graph.graph import PoseGraph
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


def square_loop(second_loop_error=(0.0, 0.0, 0.0)) -> tuple[PoseGraph, np.ndarray]:
    """A 4 m square driven twice (0.5 m steps, 32 keyframes per lap) with two loop closures between the laps
    at neighbouring keyframes; the second one off by ``second_loop_error``."""
    g = PoseGraph()
    steps = []
    for side in range(8):
        for _ in range(7):
            steps.append([0.5, 0.0, 0.0])
        steps.append([0.5, 0.0, np.pi / 2])
    pose = np.zeros(3)
    for k, s in enumerate(steps):
        g.add_node(k, pose)
        pose = np.array([pose[0] + np.cos(pose[2]) * s[0], pose[1] + np.sin(pose[2]) * s[0], pose[2] + s[2]])
    g.add_node(len(steps), pose)
    for k, s in enumerate(steps):
        g.add_edge(k, k + 1, s, MATCH, "match")
        g.add_edge(k, k + 1, [0.4, 0.0, 0.0], ODOM, "odometry")   # worse than the match: chain_poses must not use it
    travelled = 0.5 * np.arange(len(steps) + 1)
    g.add_edge(3, 35, [0.0, 0.0, 0.0], LOOP, "loop")        # the same place one lap later
    g.add_edge(4, 37, se2_compose([0.5, 0.0, 0.0], second_loop_error), LOOP, "loop")
    return g, travelled


def se2_compose(a, b):
    from rsm_graph import se2

    return se2.compose(np.asarray(a, float), np.asarray(b, float))


def test_chain_poses_compose_the_matches():
    from rsm_graph.backend.consistency import chain_poses

    g, _ = square_loop()
    chain = chain_poses(g, len(g.nodes))
    np.testing.assert_allclose(chain[32], [0.0, 0.0, 0.0], atol=1e-9)   # one lap closes exactly
    np.testing.assert_allclose(chain[4], [2.0, 0.0, 0.0], atol=1e-9)


def test_agreeing_nearby_loop_closures_are_kept():
    from rsm_graph.backend.consistency import chain_poses, conflicting_loops

    g, travelled = square_loop()
    assert conflicting_loops(g, chain_poses(g, len(g.nodes)), travelled, LoopClosureConfig()) == set()


def test_contradicting_nearby_loop_closures_are_both_reported():
    from rsm_graph.backend.consistency import chain_poses, conflicting_loops

    g, travelled = square_loop((0.0, 0.8, 0.0))   # a corridor alias: 0.8 m sideways
    loops = {n for n, e in enumerate(g.edges) if e.kind == "loop"}
    assert conflicting_loops(g, chain_poses(g, len(g.nodes)), travelled, LoopClosureConfig()) == loops
    # within the drift the chain may have over the stretches between them, they are not a contradiction
    g, travelled = square_loop((0.0, 0.1, 0.0))
    assert conflicting_loops(g, chain_poses(g, len(g.nodes)), travelled, LoopClosureConfig()) == set()


def test_loop_closures_far_apart_along_the_path_are_not_compared():
    from rsm_graph.backend.consistency import chain_poses, conflicting_loops

    g, travelled = square_loop((0.0, 0.8, 0.0))
    # the new ends are 1 m of path apart: a 0.5 m limit leaves the pair unchecked
    assert conflicting_loops(g, chain_poses(g, len(g.nodes)), travelled,
                             LoopClosureConfig(conflict_path=0.5)) == set()
