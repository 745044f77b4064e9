"""The aliasing protocol: groups of wrong loop closures consistent with each other and with the odometry."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.graph import PoseGraph as PoseGraph2D
from rsm_graph.study.groups import loop_closure_groups, pair_cycles
from rsm_graph.study.init import spanning_tree_poses
from rsm_graph.study.outliers import OutlierSpec, inject, parse_specs
from rsm_graph.study.synthetic import square_laps


@pytest.fixture(scope="module")
def odometry():
    graph, truth = square_laps(laps=4, side=15, seed=3)
    return PoseGraph2D(nodes={}, edges=tuple(e for e, o in zip(graph.edges, graph.odometry_mask()) if o)), truth


def _new(c):
    return [e for e, o in zip(c.graph.edges, c.is_outlier) if o]


def test_groups_are_spread_far_apart_and_seeded(odometry):
    graph, _ = odometry
    spec = OutlierSpec("aliasing", count=24, group_size=6, window=40, spacing=3)
    a, b = inject(graph, [spec], seed=1), inject(graph, [spec], seed=1)
    ea = _new(a)
    assert len(ea) == 24 and [(e.i, e.j) for e in ea] == [(e.i, e.j) for e in _new(b)]
    for g in range(4):
        grp = ea[6 * g: 6 * g + 6]
        assert [e.i - grp[0].i for e in grp] == [3 * m for m in range(6)]
        assert [e.j - grp[0].j for e in grp] == [3 * m for m in range(6)]
        assert abs(grp[0].i - grp[0].j) >= 40
    assert [(e.i, e.j) for e in ea] != [(e.i, e.j) for e in _new(inject(graph, [spec], seed=2))]


def test_a_group_agrees_with_the_odometry_and_a_random_group_does_not(odometry):
    """The small cycles inside an aliasing group close (χ² like real loop closures); random-group's, one
    shared measurement, close only along straight stretches."""
    graph, _ = odometry
    dead = spanning_tree_poses(graph)
    passing = {}
    for mode in ("aliasing", "random-group"):
        c = inject(graph, [OutlierSpec(mode, count=40, group_size=5, spacing=2, window=30)], seed=0)
        lc = np.nonzero(~c.graph.odometry_mask())[0]
        pairs, r2 = pair_cycles(c.graph, lc, 10, dead)
        block = (lc - c.n_original) // 5   # the injected edges come in blocks of one group each
        same = block[pairs[:, 0]] == block[pairs[:, 1]]
        pairs, r2 = pairs[same], r2[same]
        assert len(pairs) == 8 * 10
        passing[mode] = np.mean(r2 <= 16.27)
        if mode == "aliasing":
            assert np.median(r2) < 2 * 2.366  # about χ²(3): only the stated measurement noise
            labels = loop_closure_groups(c.graph, lc, 10, dead, 16.27)
            assert labels.max() + 1 <= 12  # 8 groups of 5 (a few may split at the 99.9 % gate)
    assert passing["aliasing"] >= 0.95 > passing["random-group"]


def test_first_edge_carries_the_wrong_offset_only(odometry):
    """With the per-edge noise removed, edge 0 of a group is exactly Δ ~ N(0, 0.3 m / 10°)."""
    graph, _ = odometry
    c = inject(graph, [OutlierSpec("aliasing", count=200, group_size=1, window=30)], seed=0)
    z = np.array([e.measurement for e in _new(c)])
    assert np.std(z[:, 0]) == pytest.approx(0.3, rel=0.2) and np.std(z[:, 2]) == pytest.approx(np.radians(10), rel=0.2)


def test_parse_and_errors(odometry):
    graph, _ = odometry
    s = parse_specs("aliasing:20", group_size=4, spacing=7)[0]
    assert (s.mode, s.count, s.group_size, s.spacing) == ("aliasing", 20, 4, 7)
    with pytest.raises(ValueError, match="too small for aliasing"):
        inject(graph, [OutlierSpec("aliasing", count=10, group_size=10, spacing=50)], seed=0)
    with pytest.raises(ValueError, match="spacing"):
        OutlierSpec("aliasing", count=1, spacing=0)
