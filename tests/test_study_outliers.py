"""Outlier injection: the four Sünderhauf & Protzel protocols, seeded, with the stated statistics."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph.study.outliers import OutlierSpec, inject, parse_specs, representative_information
from rsm_graph.study.synthetic import square_laps


@pytest.fixture(scope="module")
def graph():
    return square_laps(laps=3, side=10)[0]


def _new_edges(c):
    return [e for e, o in zip(c.graph.edges, c.is_outlier) if o]


def test_reproducible_and_seed_dependent(graph):
    spec = [OutlierSpec("random", count=25)]
    a, b, c = inject(graph, spec, seed=3), inject(graph, spec, seed=3), inject(graph, spec, seed=4)
    ea, eb, ec = _new_edges(a), _new_edges(b), _new_edges(c)
    assert [(e.i, e.j) for e in ea] == [(e.i, e.j) for e in eb]
    assert all(np.array_equal(x.measurement, y.measurement) for x, y in zip(ea, eb))
    assert [(e.i, e.j) for e in ea] != [(e.i, e.j) for e in ec]


def test_original_edges_untouched_and_mask(graph):
    c = inject(graph, [OutlierSpec("random", count=7)], seed=0)
    assert c.n_original == len(graph.edges) and c.is_outlier.sum() == 7
    assert c.graph.edges[: len(graph.edges)] == graph.edges
    assert not c.is_outlier[: len(graph.edges)].any()


def test_percent_is_of_real_loop_closures(graph):
    n_lc = int((~graph.odometry_mask()).sum())  # 81
    c = inject(graph, [OutlierSpec("random", percent=10.0)], seed=0)
    assert c.is_outlier.sum() == round(0.1 * n_lc)


def test_no_outlier_looks_like_odometry_or_self_loop(graph):
    c = inject(graph, parse_specs("random:300,local:300,random-group:100,local-group:100", group_size=5), seed=1)
    for e in _new_edges(c):
        assert abs(e.i - e.j) >= 2


def test_local_window(graph):
    c = inject(graph, [OutlierSpec("local", count=200, window=6)], seed=2)
    d = np.array([e.j - e.i for e in _new_edges(c)])
    assert d.min() >= 2 and d.max() <= 6


def test_groups_are_consecutive_and_share_one_measurement(graph):
    c = inject(graph, [OutlierSpec("random-group", count=20, group_size=5)], seed=0)
    new = _new_edges(c)
    assert len(new) == 20
    for g in range(4):
        grp = new[5 * g: 5 * g + 5]
        for m, e in enumerate(grp):
            assert (e.i, e.j) == (grp[0].i + m, grp[0].j + m)
            np.testing.assert_array_equal(e.measurement, grp[0].measurement)
    assert not np.array_equal(new[0].measurement, new[5].measurement)
    # a count that is not a multiple of the group size ends with a shorter group
    c = inject(graph, [OutlierSpec("local-group", count=12, group_size=5, window=20)], seed=0)
    assert c.is_outlier.sum() == 12


def test_measurement_statistics_and_information(graph):
    c = inject(graph, [OutlierSpec("random", count=4000)], seed=5)
    z = np.array([e.measurement for e in _new_edges(c)])
    assert abs(z[:, 0].std() - 0.3) < 0.02 and abs(z[:, 1].std() - 0.3) < 0.02
    assert abs(np.degrees(z[:, 2].std()) - 10.0) < 0.5
    assert abs(z[:, :2].mean()) < 0.03
    info = representative_information(graph)
    assert all(np.array_equal(e.information, info) for e in _new_edges(c))
    lc_info = [e.information for e, o in zip(graph.edges, graph.odometry_mask()) if not o]
    assert any(np.array_equal(info, m) for m in lc_info)


def test_spec_validation_and_parsing():
    with pytest.raises(ValueError, match="unknown outlier mode"):
        OutlierSpec("sideways", count=3)
    with pytest.raises(ValueError, match="exactly one"):
        OutlierSpec("random", count=3, percent=2.0)
    with pytest.raises(ValueError, match="exactly one"):
        OutlierSpec("random")
    specs = parse_specs("random:1000, local-group:200", group_size=10)
    assert [(s.mode, s.count, s.group_size) for s in specs] == [("random", 1000, 10), ("local-group", 200, 10)]
    assert parse_specs("local:2.5%")[0].percent == 2.5
    with pytest.raises(ValueError, match="MODE:COUNT"):
        parse_specs("random")
    with pytest.raises(ValueError):
        parse_specs("random:many")


def test_too_small_graph_is_a_clear_error():
    from rsm_graph.graph import Edge, PoseGraph

    tiny = PoseGraph(nodes={}, edges=(Edge(0, 1, np.zeros(3), np.eye(3)),))
    with pytest.raises(ValueError, match="too small"):
        inject(tiny, [OutlierSpec("random", count=1)])
