"""Correlative search: finds large offsets within its resolution, stays in its window, scores in [0, 1]."""
import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.frontend.correlative import correlative_search
from rsm_graph.sim.scenes import scene_pair


@pytest.mark.parametrize("seed", [1, 2])
def test_recovers_a_30_degree_1_metre_offset_to_within_its_resolution(seed):
    pair = scene_pair("room", seed, 0.0)
    centre = se2.compose(pair.true_pose, [0.6, -0.8, np.deg2rad(30)])
    res = correlative_search(pair.source, pair.target, centre, 1.2, 0.6, 0.05)
    e = se2.between(pair.true_pose, res.pose)
    assert np.hypot(e[0], e[1]) < 0.15 and abs(e[2]) < np.deg2rad(2.0)
    assert 0.0 <= res.runner_up <= res.coarse_score <= 1.0 and 0.0 < res.score <= 1.0


def test_result_stays_inside_the_window():
    pair = scene_pair("warehouse", 3, 0.0)
    centre = se2.compose(pair.true_pose, [3.0, 0.0, 0.0])   # truth outside a 0.5 m window
    res = correlative_search(pair.source, pair.target, centre, 0.5, 0.1, 0.05)
    d = se2.between(centre, res.pose)
    assert np.all(np.abs(d[:2]) <= 0.5 + 0.05 + 1e-9) and abs(d[2]) <= 0.1 + 0.05


def test_disjoint_target_returns_the_centre_with_zero_score():
    src = np.random.default_rng(0).uniform(0, 1, (50, 2))
    tgt = src + 500.0
    res = correlative_search(src, tgt, (0.0, 0.0, 0.0), 1.0, 0.2, 0.05)
    assert res.score == 0.0
    np.testing.assert_array_equal(res.pose, [0.0, 0.0, 0.0])
