"""Graduated robustness: a redescending final stage continues from the first kernel's solution."""
import numpy as np
import pytest

from rsm_graph import MatchConfig, match_scans, se2
from rsm_graph.sim.scenes import scene_pair

SINGLE = MatchConfig(final_kernel="none")
STAGED = MatchConfig(final_kernel="geman_mcclure")


def _err(true_pose, result):
    e = se2.between(true_pose, result.pose_vector())
    return np.hypot(e[0], e[1]), abs(e[2])


@pytest.mark.parametrize("seed", [56, 117])
def test_final_stage_removes_the_pull_of_movers_that_cauchy_alone_keeps(seed):
    pair = scene_pair("room", seed, 0.4)          # about 40 % of the source returns on people and carts
    guess = se2.compose(pair.true_pose, [0.05, -0.05, np.deg2rad(2.0)])
    single = match_scans(pair.source, pair.target, guess, SINGLE, initial_search="never")
    staged = match_scans(pair.source, pair.target, guess, STAGED, initial_search="never")
    t1, a1 = _err(pair.true_pose, single)
    t2, a2 = _err(pair.true_pose, staged)
    assert t1 > 0.03 or a1 > np.deg2rad(0.5)     # this scene does defeat the single stage
    assert t2 < 0.01 and a2 < np.deg2rad(0.25)
    assert staged.converged


def test_final_stage_continues_from_the_first_stage():
    pair = scene_pair("warehouse", 4, 0.2)
    guess = se2.compose(pair.true_pose, [0.1, 0.05, 0.03])
    # no thinning: the two histories are then directly comparable
    cfg = MatchConfig(source_spacing=0.0, final_kernel="geman_mcclure")
    single = match_scans(pair.source, pair.target, guess, replace_final(cfg, "none"), initial_search="never")
    staged = match_scans(pair.source, pair.target, guess, cfg, initial_search="never")
    n = single.iterations
    assert staged.iterations > n                  # the final stage ran at least one iteration ...
    np.testing.assert_allclose(staged.cost_history[:n], single.cost_history)   # ... after the same first stage
    assert np.hypot(*se2.between(single.pose_vector(), staged.pose_vector())[:2]) < 0.05


def test_result_weights_are_the_final_kernels():
    pair = scene_pair("room", 8, 0.3)
    # point-to-point rows without thinning: the residual norm of every weighted point is known
    cfg = MatchConfig(metric="point_to_point", source_spacing=0.0, final_kernel="geman_mcclure")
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


def test_em_and_same_kernel_run_one_stage():
    pair = scene_pair("room", 9, 0.1)
    guess = se2.compose(pair.true_pose, [0.05, 0.0, 0.02])
    for kernel in ("em", "geman_mcclure"):
        a = match_scans(pair.source, pair.target, guess, MatchConfig(kernel=kernel, final_kernel="geman_mcclure"),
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
