"""The "quality without ground truth" section: residual χ² of the edges against their covariances, steps
on odometry only, degenerate stretches; and keyframes_covariance.txt read back."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import chi2, se2
from rsm_graph.backend.graph import whitened_chi2
from rsm_graph.errors import InputError
from rsm_graph.graph import PoseGraph
from rsm_graph.io.covariance import read_covariances, write_covariances
from rsm_graph.quality import degenerate_stretches, quality_report

ODO = np.diag([0.05 ** 2, 0.05 ** 2, np.radians(2.0) ** 2])
MATCH = np.diag([0.01 ** 2, 0.01 ** 2, np.radians(0.5) ** 2])


def test_degenerate_stretches_are_runs_of_degenerate_steps():
    acts = ["keep", "degenerate", "degenerate", "keep", "degenerate", "drop", "degenerate"]
    # step k joins keyframes k and k + 1
    assert degenerate_stretches(acts) == [(1, 3), (4, 5), (6, 7)]
    assert degenerate_stretches(["keep"] * 3) == []


def test_quality_report_counts_odometry_only_steps_and_loop_residuals():
    poses = np.array([[k * 1.0, 0.0, 0.0] for k in range(6)])
    g = PoseGraph()
    for k, p in enumerate(poses):
        g.add_node(k, p)
    for k in range(5):
        g.add_edge(k, k + 1, [1.0, 0.0, 0.0], ODO, "odometry")
        if k != 2:  # the match of step 2 → 3 was dropped
            g.add_edge(k, k + 1, [1.0, 0.0, 0.0], MATCH, "match")
    # a loop closure 0 → 5 whose measurement is 5 cm off along x: χ² = 25 in units of its 1 cm sigma
    g.add_edge(0, 5, [5.05, 0.0, 0.0], MATCH, "loop")
    g.add_edge(1, 4, [3.0, 0.001, 0.0], MATCH, "loop")
    stamps = np.arange(6) * 2.0
    q = quality_report(g, poses, stamps, ["keep", "keep", "drop", "degenerate", "degenerate"], [6.0])
    assert q.keyframe_steps == 5 and q.odometry_only_steps == 1 and q.odometry_only_share == pytest.approx(0.2)
    (a, b) = q.loop_residuals
    assert a.keyframes == (0, 5) and a.stamps == (0.0, 10.0)
    assert a.chi2 == pytest.approx(whitened_chi2(g.edges[-2], poses[0], poses[5]), rel=1e-4)
    assert a.chi2 == pytest.approx(25.0, rel=1e-3) and b.chi2 == pytest.approx(0.01, rel=1e-2)
    assert q.gate_chi2 == chi2.quantile(0.95)
    assert q.loop_summary.edges == 2 and q.loop_summary.over_gate == 1
    assert q.match_summary.edges == 4 and q.match_summary.over_gate == 0
    assert q.degenerate_steps == 2
    (s,) = q.degenerate_stretches
    assert s.keyframes == (3, 5) and s.stamps == (6.0, 10.0)
    assert q.torn_stamps == (6.0,)
    assert q.position_sigma_m is None and a.standardized_chi2 is None  # no marginals given


def test_covariance_file_round_trips(tmp_path):
    rng = np.random.default_rng(1)
    a = rng.normal(size=(4, 3, 3))
    cov = a @ np.transpose(a, (0, 2, 1))
    stamps = np.array([0.5, 1.25, 2.0, 3.1])
    write_covariances(tmp_path / "c.txt", stamps, cov)
    t, c = read_covariances(tmp_path / "c.txt")
    np.testing.assert_array_equal(t, stamps)
    np.testing.assert_array_equal(c, cov)
    assert (tmp_path / "c.txt").read_text().startswith("# stamp cov_xx cov_xy cov_xt cov_yy cov_yt cov_tt")
    (tmp_path / "bad.txt").write_text("1.0 0.1 0 0 0.1 0\n")
    with pytest.raises(InputError, match=r"bad.txt:1: expected 7 fields"):
        read_covariances(tmp_path / "bad.txt")


def test_loop_residual_is_the_factor_error_of_gtsam():
    # the residual's χ² is GTSAM's own BetweenFactor error (× 2) at the same poses
    import gtsam

    pi, pj = np.array([0.3, -0.2, 0.4]), np.array([2.0, 1.0, -0.3])
    z = se2.compose(se2.between(pi, pj), [0.02, -0.01, 0.01])
    g = PoseGraph()
    g.add_node(0, pi)
    g.add_node(1, pj)
    e = g.add_edge(0, 1, z, MATCH, "loop")
    f = gtsam.BetweenFactorPose2(0, 1, gtsam.Pose2(*z), gtsam.noiseModel.Gaussian.Covariance(MATCH))
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(*pi))
    v.insert(1, gtsam.Pose2(*pj))
    q = quality_report(g, np.array([pi, pj]), [0.0, 1.0], ["keep"], [])
    assert q.loop_residuals[0].chi2 == pytest.approx(2.0 * f.error(v), rel=1e-4)
    assert whitened_chi2(e, pi, pj) == pytest.approx(2.0 * f.error(v), rel=1e-9)


def test_png_ellipse_is_the_95_percent_contour_of_the_position_covariance():
    from rsm_graph.io.plot import CHI2_2_95, ellipse_outline

    cov = np.array([[0.04, 0.015], [0.015, 0.01]])
    pts = ellipse_outline([2.0, -1.0], cov) - [2.0, -1.0]
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", pts, np.linalg.inv(cov), pts), CHI2_2_95, rtol=1e-9)
    assert CHI2_2_95 == pytest.approx(-2.0 * np.log(0.05))  # χ²(2) quantile in closed form
