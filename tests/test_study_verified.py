"""Our 'verified' method: exact where the screened method is, and it picks the self-consistent solution."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph.graph import PoseGraph as PoseGraph2D
from rsm_graph.metrics import ate
from rsm_graph.study import solve
from rsm_graph.study.init import spanning_tree_poses
from rsm_graph.study.outliers import inject, parse_specs
from rsm_graph.study.synthetic import square_laps
from rsm_graph.study.verify import chi2_isf, normalised_chi2


@pytest.fixture(scope="module")
def laps():
    graph, truth = square_laps(laps=3, side=10, seed=0)
    return graph, np.array([truth[k] for k in sorted(truth)])


def test_chi2_quantiles():
    assert chi2_isf(0.01, 3) == pytest.approx(solve.CHI2_3DOF_99, rel=1e-12)
    assert chi2_isf(0.001, 3) == pytest.approx(solve.CHI2_3DOF_999, rel=1e-12)


@pytest.mark.parametrize("mix", ["random:40,local-group:10", "aliasing:20"])
def test_rejects_every_wrong_loop_closure(laps, mix):
    """No wrong loop closure accepted; a few real ones may be left out (here the Cauchy stage's trusted
    set wins the choice and drops 4–5 of 81), which costs under 10 % of the outlier-free ATE."""
    graph, truth = laps
    c = inject(graph, parse_specs(mix, group_size=5, window=20, spacing=2), seed=0)
    free = ate(solve.solve(graph, solve.parse_method("none")).poses, truth).rmse
    ours = solve.solve(c.graph, solve.parse_method("verified"))
    wrong = c.is_outlier[ours.lc_index]
    assert not (ours.lc_accepted & wrong).any() and (ours.lc_accepted | wrong).sum() >= len(wrong) - 6
    assert ate(ours.poses, truth).rmse <= 1.1 * free
    l2 = ate(solve.solve(c.graph, solve.parse_method("none")).poses, truth).rmse
    assert l2 > 3 * free  # the wrong loop closures do hurt least squares


def test_normalised_chi2_tells_a_bent_solution_from_a_consistent_one(laps):
    """Accepting wrong loop closures and fitting them costs odometry χ²: the score rises an order of
    magnitude above that of the verified set (which is of order 1: its expectation leaves out the share of
    the χ² that the odometry takes)."""
    graph, truth = laps
    c = inject(graph, parse_specs("aliasing:20", group_size=5, window=20, spacing=2), seed=1)
    lc = np.nonzero(~c.graph.odometry_mask())[0]
    l2 = solve.solve(c.graph, solve.parse_method("none"))             # fits everything, wrong included
    clean = solve.solve(c.graph, solve.parse_method("verified"))
    everything = np.ones(len(lc), dtype=bool)
    bent = normalised_chi2(c.graph, l2.ids, l2.poses, everything, lc)
    good = normalised_chi2(c.graph, clean.ids, clean.poses, clean.lc_accepted, lc)
    assert not (clean.lc_accepted & c.is_outlier[clean.lc_index]).any()
    assert good < 3.0 and 10 * good < bent


def test_no_loop_closures_at_all_is_dead_reckoning():
    graph, _ = square_laps(laps=1, side=10, seed=0)
    odo = PoseGraph2D(nodes={}, edges=tuple(e for e, o in zip(graph.edges, graph.odometry_mask()) if o))
    ours = solve.solve(odo, solve.parse_method("verified"))
    np.testing.assert_allclose(ours.poses, spanning_tree_poses(odo)[1], atol=1e-6)
    assert len(ours.lc_accepted) == 0


def test_gnc_tls_auto_threshold(laps):
    """gnc-tls-auto: threshold χ²₃(1 − α/L) · s from a Cauchy pilot; it copes with the local groups."""
    from rsm_graph.study.verify import auto_inlier_threshold

    graph, truth = laps
    c = inject(graph, parse_specs("random:40,local-group:10", group_size=5, window=20), seed=0)
    lc = np.nonzero(~c.graph.odometry_mask())[0]
    ids, p0 = spanning_tree_poses(c.graph)
    th = auto_inlier_threshold(c.graph, ids, p0, lc)
    assert 0 < th <= chi2_isf(0.01 / len(lc), 3)
    free = ate(solve.solve(graph, solve.parse_method("none")).poses, truth).rmse
    gnc = solve.solve(c.graph, solve.parse_method("gnc-tls-auto"))
    assert ate(gnc.poses, truth).rmse < 1.1 * free
    assert not (gnc.lc_accepted & c.is_outlier[gnc.lc_index]).any()


def test_answer_is_the_least_squares_optimum_of_its_accepted_set(laps):
    """The folded graph is exact only to first order; the polish makes the answer the full graph's
    least-squares optimum with the accepted loop closures, which L2 on that subgraph reproduces."""
    graph, _ = laps
    c = inject(graph, parse_specs("aliasing:20", group_size=5, window=20, spacing=2), seed=2)
    ours = solve.solve(c.graph, solve.parse_method("verified"))
    keep = set(int(k) for k in ours.lc_index[ours.lc_accepted])
    odo = c.graph.odometry_mask()
    sub = PoseGraph2D(nodes={}, edges=tuple(e for k, (e, o) in enumerate(zip(c.graph.edges, odo)) if o or k in keep))
    l2 = solve.solve(sub, solve.parse_method("none"))
    assert l2.ids == ours.ids
    np.testing.assert_allclose(ours.poses, l2.poses, atol=1e-4)


def test_real_place_recognition_graph_keeps_the_robust_kernel(shared_data):
    """Bovisa06 as given (real BoW loop closures, GPS truth of every 10th pose): the robust candidate wins
    there, and the evidence step vetoes a group of it; the answer keeps the candidate's Cauchy cost on the
    rest (least squares on its trusted set alone is 1.3× worse against the GPS), so it is within 1.1× of
    Cauchy on every loop closure."""
    from rsm_graph.io.g2o import read_graph
    from rsm_graph.study.ground_truth import common, read_ground_truth, remap_ids

    pg = shared_data / "posegraph" / "rrr-bovisa"
    graph = read_graph(pg / "Bovisa06_odometry_bow_tr.g2o")
    gps = remap_ids(read_ground_truth(pg / "Bovisa06_GT_GPS.g2o"), 10)
    err = {}
    for name in ("cauchy", "verified"):
        sol = solve.solve(graph, solve.parse_method(name))
        err[name] = ate(*common(sol.ids, sol.poses, gps)).rmse
    assert err["verified"] <= 1.1 * err["cauchy"], err


def test_lone_real_loop_closures_cut_off_by_the_scale_are_taken_back(shared_data):
    """intel + 100 aliasing loop closures: intel's real residuals have a heavy tail (r² up to 40× their
    median), so the χ² stages at the set's own scale cut off two lone real loop closures that no accepted
    neighbour vouches for; judged by the evidence after the rest, they come back, and no wrong one does."""
    from rsm_graph.io.g2o import read_graph

    graph = read_graph(shared_data / "posegraph" / "sesync" / "intel.g2o")
    c = inject(graph, parse_specs("aliasing:100"), seed=0)
    ours = solve.solve(c.graph, solve.parse_method("verified"))
    wrong = c.is_outlier[ours.lc_index]
    assert ours.lc_accepted[~wrong].all()
    assert not ours.lc_accepted[wrong].any()
