"""Folded odometry chains: the reduced least-squares solution is the full one."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.graph import PoseGraph as PoseGraph2D
from rsm_graph.study import solve
from rsm_graph.study.init import spanning_tree_poses
from rsm_graph.study.reduce import reduce_graph
from rsm_graph.study.synthetic import square_laps


@pytest.fixture(scope="module")
def sparse_loops():
    """Four laps with a loop closure at every 7th pose only, so there are long odometry chains."""
    graph, truth = square_laps(laps=4, side=12, sigma_xy=0.05, sigma_theta=0.01, seed=2)
    odo = graph.odometry_mask()
    edges = [e for k, (e, o) in enumerate(zip(graph.edges, odo)) if o or e.j % 7 == 0]
    # one odometry edge reversed, to pin the orientation handling
    e = edges[5]
    edges[5] = type(e)(e.j, e.i, se2.inverse(e.measurement), e.information)
    return PoseGraph2D(nodes={}, edges=tuple(edges))


def test_folded_solution_matches_the_full_one(sparse_loops):
    g = sparse_loops
    ids, p0 = spanning_tree_poses(g)
    R = reduce_graph(g, (ids, p0))
    n_lc = int((~g.odometry_mask()).sum())
    assert len(R.key) < len(ids) / 2 and (~R.inlier).sum() == n_lc
    lcs = np.nonzero(~R.inlier)[0]
    result, _ = solve._lm(R.factor_graph(lcs), solve.to_values(R.key_ids, p0[R.key]), solve.lm_params())
    folded = R.expand(solve.values_to_array(result))
    full = solve.solve(g, solve.parse_method("none")).poses
    np.testing.assert_allclose(folded[:, :2], full[:, :2], atol=2e-3)
    np.testing.assert_allclose(se2.wrap_angle(folded[:, 2] - full[:, 2]), 0, atol=2e-4)


def test_chains_are_cut_by_heading_variance(sparse_loops):
    ids, p0 = spanning_tree_poses(sparse_loops)
    loose, tight = reduce_graph(sparse_loops, (ids, p0), 1.0), reduce_graph(sparse_loops, (ids, p0), 0.5 * 0.01 ** 2)
    assert len(tight.key) == len(ids)  # every step (heading variance 0.01²) crosses a cut
    assert len(loose.key) < len(tight.key)
    np.testing.assert_allclose(tight.expand(p0[tight.key]), p0)
