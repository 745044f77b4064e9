"""Graduated robustness: a redescending final stage continues from the first kernel's solution."""
import numpy as np
import pytest

from rsm_graph import MatchConfig, match_scans, se2
from rsm_graph.sim.scenes import scene_pair

SINGLE = MatchConfig(final_kernel="none")
ALWAYS = -1.0   # final_accept_z that keeps the final stage whatever it did
# the mechanics of the stage itself: on every match, whatever its inlier ratio
STAGED = MatchConfig(final_kernel="geman_mcclure", final_max_inlier_ratio=1.0)
FORCED = MatchConfig(final_kernel="geman_mcclure", final_accept_z=ALWAYS, final_max_inlier_ratio=1.0)


def _err(true_pose, result):
    e = se2.between(true_pose, result.pose_vector())
    return np.hypot(e[0], e[1]), abs(e[2])


@pytest.mark.parametrize("seed", [56, 117])
def test_final_stage_removes_the_pull_of_movers_that_cauchy_alone_keeps(seed):
    pair = scene_pair("room", seed, 0.4)          # about 40 % of the source returns on people and carts
    guess = se2.compose(pair.true_pose, [0.05, -0.05, np.deg2rad(2.0)])
    single = match_scans(pair.source, pair.target, guess, SINGLE, initial_search="never")
    staged = match_scans(pair.source, pair.target, guess, FORCED, initial_search="never")
    t1, a1 = _err(pair.true_pose, single)
    t2, a2 = _err(pair.true_pose, staged)
    assert t1 > 0.03 or a1 > np.deg2rad(0.5)     # this scene does defeat the single stage
    assert t2 < 0.01 and a2 < np.deg2rad(0.25)
    assert staged.converged


def test_final_stage_continues_from_the_first_stage():
    pair = scene_pair("warehouse", 4, 0.2)
    guess = se2.compose(pair.true_pose, [0.1, 0.05, 0.03])
    # no thinning: the two histories are then directly comparable
    cfg = MatchConfig(source_spacing=0.0, final_kernel="geman_mcclure", final_accept_z=ALWAYS,
                      final_max_inlier_ratio=1.0)
    single = match_scans(pair.source, pair.target, guess, replace_final(cfg, "none"), initial_search="never")
    staged = match_scans(pair.source, pair.target, guess, cfg, initial_search="never")
    n = single.iterations
    assert staged.iterations > n                  # the final stage ran at least one iteration ...
    np.testing.assert_allclose(staged.cost_history[:n], single.cost_history)   # ... after the same first stage
    assert np.hypot(*se2.between(single.pose_vector(), staged.pose_vector())[:2]) < 0.05


def test_result_weights_are_the_final_kernels():
    pair = scene_pair("room", 8, 0.3)
    # point-to-point rows without thinning: the residual norm of every weighted point is known
    cfg = MatchConfig(metric="point_to_point", source_spacing=0.0, final_kernel="geman_mcclure",
                      final_accept_z=ALWAYS, final_max_inlier_ratio=1.0)
    r = match_scans(pair.source, pair.target, pair.true_pose, cfg, initial_search="never")
    m = np.isfinite(r.residuals) & (r.weights > 0)
    m2 = 2 * r.residuals[m] ** 2                   # squared residual norm (residuals are per row dimension)
    w = r.weights[m]
    # whatever the scale: Geman-McClure has w^(-1/2) = 1 + s^2/c^2, Cauchy has 1/w = 1 + s^2/c^2
    def affine_misfit(y):
        a = np.c_[np.ones_like(m2), m2]
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        return np.max(np.abs(a @ coef - y)) / np.ptp(y), coef[0]
    gm_misfit, gm_intercept = affine_misfit(w ** -0.5)
    cauchy_misfit, _ = affine_misfit(1.0 / w)
    assert gm_misfit < 1e-6 and abs(gm_intercept - 1.0) < 1e-6
    assert cauchy_misfit > 0.01


def test_final_stage_is_kept_only_where_it_fits_clearly_tighter():
    # movers inflate the first stage's fit: the final stage's median residual drops far below it
    pair = scene_pair("room", 56, 0.4)
    guess = se2.compose(pair.true_pose, [0.05, -0.05, np.deg2rad(2.0)])
    single = match_scans(pair.source, pair.target, guess, SINGLE, initial_search="never")
    staged = match_scans(pair.source, pair.target, guess, STAGED, initial_search="never")
    never = match_scans(pair.source, pair.target, guess, MatchConfig(final_kernel="geman_mcclure",
                        final_accept_z=1e6, final_max_inlier_ratio=1.0), initial_search="never")
    assert staged.iterations > single.iterations
    assert np.median(staged.residuals[np.isfinite(staged.residuals)]) < \
        0.8 * np.median(single.residuals[np.isfinite(single.residuals)])
    np.testing.assert_array_equal(never.pose_vector(), single.pose_vector())   # a huge z rejects every time
    assert never.cost_history == single.cost_history

    # a static pair: the final stage only re-weights a good fit, so the first stage's estimate stands
    pair = scene_pair("room", 12, 0.0)
    guess = se2.compose(pair.true_pose, [0.05, -0.03, 0.02])
    single = match_scans(pair.source, pair.target, guess, SINGLE, initial_search="never")
    staged = match_scans(pair.source, pair.target, guess, STAGED, initial_search="never")
    forced = match_scans(pair.source, pair.target, guess, FORCED, initial_search="never")
    assert not np.array_equal(forced.pose_vector(), single.pose_vector())      # the stage did move it ...
    np.testing.assert_array_equal(staged.pose_vector(), single.pose_vector())  # ... and was not kept
    assert staged.cost_history == single.cost_history


def test_acceptance_threshold_is_the_standard_error_of_a_difference_of_medians():
    from rsm_graph.frontend.matcher import _MEDIAN_DIFF_SE, _fits_tighter

    # the constant: spread of 1 - median(b)/median(a) for two independent half-normal samples of n
    rng = np.random.default_rng(0)
    n = 400
    a = np.abs(rng.normal(size=(4000, n)))
    b = np.abs(rng.normal(size=(4000, n)))
    spread = np.std(1.0 - np.median(b, axis=1) / np.median(a, axis=1))
    assert abs(spread * np.sqrt(n) / _MEDIAN_DIFF_SE - 1.0) < 0.05

    # z = 2 with n = 400 matched points: a drop of the median by more than 16.5 % is needed
    first = np.full(n, 0.01)
    for factor, kept in ((0.82, True), (0.85, False), (1.1, False)):
        assert _fits_tighter(np.full(n, 0.01 * factor), first, 2.0, 0.0) is kept
    assert _fits_tighter(np.full(n, 0.02), first, -1.0, 0.0)   # negative z: always
    # ... and the drop must exceed the scale floor in metres: 10 -> 5 mm is kept above a 2 mm floor, not a 6 mm one
    half = np.full(n, 0.005)
    assert _fits_tighter(half, first, 2.0, 0.002) and not _fits_tighter(half, first, 2.0, 0.006)


def test_em_and_same_kernel_run_one_stage():
    pair = scene_pair("room", 9, 0.1)
    guess = se2.compose(pair.true_pose, [0.05, 0.0, 0.02])
    for kernel in ("em", "geman_mcclure"):
        a = match_scans(pair.source, pair.target, guess, MatchConfig(kernel=kernel, final_kernel="geman_mcclure",
                                                                     final_max_inlier_ratio=1.0),
                        initial_search="never")
        b = match_scans(pair.source, pair.target, guess, MatchConfig(kernel=kernel, final_kernel="none"),
                        initial_search="never")
        np.testing.assert_array_equal(a.pose_vector(), b.pose_vector())
        assert a.cost_history == b.cost_history


def test_final_kernel_is_validated():
    from rsm_graph.config import from_dict
    from rsm_graph.errors import ConfigError

    assert from_dict(MatchConfig, {"final_kernel": "tukey"}).final_kernel == "tukey"
    with pytest.raises(ConfigError, match="final_kernel"):
        from_dict(MatchConfig, {"final_kernel": "huber"})   # not redescending


def replace_final(cfg, final):
    from dataclasses import replace

    return replace(cfg, final_kernel=final)


def test_a_failed_match_on_a_thinned_source_still_reports_every_point():
    xs = np.linspace(0, 30, 600)                 # densely sampled: thinning keeps about 300 of 600
    source = np.c_[xs, 0.02 * np.sin(xs)]
    target = source[::50] + 1000.0               # nothing within any gate
    r = match_scans(source, target, None, initial_search="never")
    assert not r.converged
    assert r.weights.shape == r.dynamic.shape == (len(source),)


def test_default_runs_the_final_stage_only_where_many_points_are_unexplained():
    """final_max_inlier_ratio: a match that explains nearly every point is left as the first stage made it."""
    default = MatchConfig()
    assert default.final_kernel == "geman_mcclure" and default.final_max_inlier_ratio < 1.0
    for seed, movers, runs in ((56, 0.4, True), (12, 0.0, False)):
        pair = scene_pair("room", seed, movers)
        guess = se2.compose(pair.true_pose, [0.05, -0.05, np.deg2rad(2.0)])
        single = match_scans(pair.source, pair.target, guess, SINGLE, initial_search="never")
        staged = match_scans(pair.source, pair.target, guess, default, initial_search="never")
        assert (single.inlier_ratio < default.final_max_inlier_ratio) == runs
        assert (staged.iterations > single.iterations) == runs
        if not runs:
            assert staged.cost_history == single.cost_history
            np.testing.assert_array_equal(staged.pose_vector(), single.pose_vector())
