"""match_scans: exact recovery, the seed scene, large initial errors, the composition bug, bad input."""
import numpy as np
import pytest

from rsm_graph import MatchConfig, MatchResult, match_scans, se2
from rsm_graph.frontend.correspondences import prepare_target
from rsm_graph.sim.scenes import scene_pair, seed_scene


def _err(true_pose, result):
    e = se2.between(true_pose, result.pose_vector())
    return np.hypot(e[0], e[1]), abs(e[2])


def test_exact_recovery_point_to_point_on_identical_points():
    rng = np.random.default_rng(0)
    target = rng.uniform(-5, 5, size=(300, 2))
    true = np.array([0.4, -0.3, 0.2])
    source = se2.transform_points(se2.inverse(true), target)
    r = match_scans(source, target, None, MatchConfig(metric="point_to_point", kernel="l2"))
    assert r.converged
    np.testing.assert_allclose(r.pose_vector(), true, atol=1e-9)
    assert r.inlier_ratio == 1.0


def test_exact_recovery_point_to_line_on_noiseless_room():
    pair = scene_pair("room", 3, 0.0, noise=0.0, dropout=0.0)
    r = match_scans(pair.source, pair.target, None)
    t, a = _err(pair.true_pose, r)
    assert t < 1e-3 and a < np.deg2rad(0.01)


def test_seed_scene_meets_the_issue_targets_and_beats_l2():
    s = seed_scene()
    r = match_scans(s.source, s.target)
    t, a = _err(s.true_pose, r)
    assert t < 0.01 and np.rad2deg(a) < 0.1
    assert r.dynamic[s.source_moving].mean() > 0.8       # the pedestrian is flagged
    assert r.dynamic[~s.source_moving].mean() < 0.1


def _kabsch(p, q):
    """Least-squares rigid transform mapping p onto q (rows paired)."""
    mp, mq = p.mean(0), q.mean(0)
    u, _, vt = np.linalg.svd((p - mp).T @ (q - mq))
    rot = (u @ vt).T
    if np.linalg.det(rot) < 0:
        vt[-1] *= -1
        rot = (u @ vt).T
    th = np.arctan2(rot[1, 0], rot[0, 0])
    return np.array([*(mq - rot @ mp), th])


def _icp_kabsch(source, target, buggy: bool, iters=30):
    tree = prepare_target(target).tree
    pose = np.zeros(3)
    for _ in range(iters):
        moved = se2.transform_points(pose, source)
        _, j = tree.query(moved)
        if buggy:
            # the seed's bug: Kabsch on the *untransformed* source (an absolute solution) composed again
            pose = se2.compose(pose, _kabsch(source, target[j]))
        else:
            pose = se2.compose(_kabsch(moved, target[j]), pose)
    return pose


def test_seed_composition_bug_diverges_while_the_correct_composition_recovers():
    s = seed_scene()
    static_s, static_t = s.source[~s.source_moving], s.target[~s.target_moving]
    for src, tgt in ((s.source, s.target), (static_s, static_t)):
        bad = _icp_kabsch(src, tgt, buggy=True)
        assert np.hypot(*se2.between(s.true_pose, bad)[:2]) > 1.0    # it runs away from the solution
    # the same plain (non-robust) Kabsch ICP, composed correctly, recovers the motion on the static part
    good = _icp_kabsch(static_s, static_t, buggy=False)
    assert np.hypot(*se2.between(s.true_pose, good)[:2]) < 0.01
    assert abs(se2.between(s.true_pose, good)[2]) < np.deg2rad(0.1)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_large_initial_error_converges_with_the_search(seed):
    pair = scene_pair(("room", "warehouse", "room")[seed % 3], seed, 0.2)
    guess = se2.compose(pair.true_pose, [0.7, -0.7, np.deg2rad(30)])
    r = match_scans(pair.source, pair.target, guess)
    t, a = _err(pair.true_pose, r)
    assert t < 0.05 and a < np.deg2rad(1.0)


def test_never_searching_from_a_far_guess_does_not_pretend_success():
    pair = scene_pair("room", 5, 0.0)
    guess = se2.compose(pair.true_pose, [0.0, 0.0, np.deg2rad(150)])
    r = match_scans(pair.source, pair.target, guess, initial_search="never")
    t, a = _err(pair.true_pose, r)
    assert a > np.deg2rad(1.0)  # the scene: a local match cannot turn 150° back
    assert r.inlier_ratio < MatchConfig().auto_min_inlier_ratio


def test_prepared_target_gives_the_same_result_and_inputs_are_untouched():
    pair = scene_pair("warehouse", 2, 0.1)
    src, tgt = pair.source.copy(), pair.target.copy()
    a = match_scans(pair.source, pair.target, pair.true_pose)
    b = match_scans(pair.source, prepare_target(pair.target), pair.true_pose)
    np.testing.assert_array_equal(a.pose_vector(), b.pose_vector())
    np.testing.assert_array_equal(src, pair.source)
    np.testing.assert_array_equal(tgt, pair.target)


def test_result_fields_and_types():
    s = seed_scene()
    r = match_scans(s.source, s.target, (0.3, -0.1, 0.2))
    assert isinstance(r, MatchResult)
    assert isinstance(r.pose, np.ndarray) and r.pose.shape == (3,)
    assert r.covariance.shape == (3, 3) and np.all(np.linalg.eigvalsh(r.covariance) > 0)
    assert r.weights.shape == (len(s.source),) and r.dynamic.dtype == bool
    assert 0 <= r.inlier_ratio <= 1 and r.iterations >= 1 and len(r.cost_history) >= 1
    with pytest.raises(Exception):
        r.inlier_ratio = 0.5   # frozen


def test_prior_weights_of_zero_remove_points():
    s = seed_scene()
    prior = np.where(s.source_moving, 0.0, 1.0)
    r = match_scans(s.source, s.target, None, MatchConfig(kernel="l2"), prior_weights=prior)
    assert np.all(r.weights[s.source_moving] == 0)
    assert r.dynamic[s.source_moving].all()
    assert _err(s.true_pose, r)[0] < 0.01


def test_disjoint_scans_fail_cleanly_without_nan():
    rng = np.random.default_rng(0)
    target = rng.uniform(0, 1, size=(50, 2))
    source = rng.uniform(100, 101, size=(50, 2))
    r = match_scans(source, target, None, initial_search="never")
    assert not r.converged
    assert np.isfinite(r.pose_vector()).all() and np.isfinite(r.covariance).all()


def test_a_match_the_scans_cannot_determine_returns_the_guess_with_no_information():
    # five source points among eight unrelated target points: the first steps pair a few of them, then
    # the annealed gate leaves fewer than three and no pose is determined (the last steps drifted 0.7 m)
    rng = np.random.default_rng(1)
    target = rng.uniform(-3, 3, size=(8, 2))
    source = rng.uniform(-3, 3, size=(5, 2))
    guess = np.zeros(3)
    r = match_scans(source, target, guess, initial_search="never")
    assert not r.converged
    np.testing.assert_allclose(r.pose_vector(), guess)
    assert np.all(np.diag(r.covariance)[:2] >= 1e4)
    far = rng.uniform(0, 1, size=(50, 2)) + [10.0, 0.0]   # nothing within the gate or the search window
    r = match_scans(far, target, [0.3, -0.2, 0.1])
    assert not r.converged
    np.testing.assert_allclose(r.pose_vector(), [0.3, -0.2, 0.1])


@pytest.mark.parametrize("source, message", [
    (np.zeros((5, 3)), "shape"),
    (np.zeros(10), "shape"),
    (np.array([[0.0, 1.0], [np.nan, 0.0], [1.0, 1.0], [2.0, 2.0]]), "NaN or inf"),
    (np.array([[0.0, 1.0], [np.inf, 0.0], [1.0, 1.0], [2.0, 2.0]]), "NaN or inf"),
    (np.zeros((2, 2)), "at least 3"),
    ([["a", "b"]], "numbers"),
])
def test_bad_source_raises_value_error(source, message):
    target = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(ValueError, match=message):
        match_scans(source, target)


def test_bad_target_guess_and_weights_raise_value_error():
    pts = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(ValueError, match="target"):
        match_scans(pts, pts[:2])
    with pytest.raises(ValueError, match="initial_guess"):
        match_scans(pts, pts, (0.0, np.nan, 0.0))
    with pytest.raises(ValueError, match="prior_weights"):
        match_scans(pts, pts, None, prior_weights=np.ones(5))
    with pytest.raises(ValueError, match="prior_weights"):
        match_scans(pts, pts, None, prior_weights=np.full(20, 1.5))
    with pytest.raises(ValueError, match="initial_search"):
        match_scans(pts, pts, initial_search="sometimes")


@pytest.mark.parametrize("kernel", ["l2", "huber", "tukey", "cauchy", "geman_mcclure", "em"])
def test_every_kernel_aligns_a_static_pair(kernel):
    pair = scene_pair("room", 21, 0.0)
    guess = se2.compose(pair.true_pose, [0.1, -0.1, 0.05])
    r = match_scans(pair.source, pair.target, guess, MatchConfig(kernel=kernel))
    t, a = _err(pair.true_pose, r)
    assert t < 0.02 and a < np.deg2rad(0.5)


def test_config_is_validated_through_from_dict():
    from rsm_graph.config import from_dict
    from rsm_graph.errors import ConfigError

    cfg = from_dict(MatchConfig, {"kernel": "tukey", "persistence": {"window": 3}})
    assert cfg.kernel == "tukey" and cfg.persistence.window == 3
    with pytest.raises(ConfigError, match="valid keys"):
        from_dict(MatchConfig, {"kernal": "tukey"})
    with pytest.raises(ConfigError, match="keep_ratio"):
        from_dict(MatchConfig, {"keep_ratio": 1.5})
    with pytest.raises(ConfigError):
        from_dict(MatchConfig, {"min_correspondence_distance": 2.0, "max_correspondence_distance": 1.0})


def test_thinning_keeps_one_point_per_spacing_and_results_cover_every_point():
    from rsm_graph.frontend.correspondences import thin_along_scan

    xs = np.linspace(0, 10, 1001)                       # 1 cm apart along a line
    line = np.c_[xs, np.zeros_like(xs)]
    keep = thin_along_scan(line, 0.1)
    assert len(keep) == 101 and keep[0] == 0
    np.testing.assert_allclose(np.diff(line[keep, 0]), 0.1, atol=0.011)
    assert thin_along_scan(line[:20], 0.1) is None       # too few points to thin
    assert thin_along_scan(line, 0.0) is None
    pair = scene_pair("room", 6, 0.2)
    r = match_scans(pair.source, pair.target, pair.true_pose)
    assert r.weights.shape == r.dynamic.shape == r.residuals.shape == (len(pair.source),)
    dense = match_scans(pair.source, pair.target, pair.true_pose, MatchConfig(source_spacing=0.0))
    assert _err(pair.true_pose, r)[0] < 0.01 and _err(pair.true_pose, dense)[0] < 0.01


def test_scalar_3x3_solve_matches_numpy():
    from rsm_graph.frontend.evaluation import solve3

    rng = np.random.default_rng(11)
    for _ in range(20):
        a = rng.normal(size=(6, 3))
        h, g = a.T @ a, rng.normal(size=3)
        np.testing.assert_allclose(solve3(h, g, 1e-9), np.linalg.solve(h + 1e-9 * np.eye(3), g), rtol=1e-9)
    assert solve3(np.zeros((3, 3)), np.ones(3), 0.0) is None


def test_thinned_search_finds_the_walls_when_close_movers_dominate_the_beams():
    """A room with a third of the returns on people and carts near the robot and a guess 0.9 m / 26 deg
    off: scored on every beam the correlative search's winners are the movers' alignments; scored on
    the evenly spaced source (search_thinned) it also proposes the walls' alignment, which the choice
    among the refined candidates then takes."""
    pair = scene_pair("room", 90068, 0.35, beams=271, fov=2 * np.pi, max_range=12.0, noise=0.015)
    guess = np.array([0.71892406, -0.49356574, 0.60706499])

    def error(cfg):
        e = se2.between(pair.true_pose, match_scans(pair.source, pair.target, guess, cfg).pose_vector())
        return float(np.hypot(e[0], e[1])), float(abs(e[2]))

    t, a = error(MatchConfig(search_thinned=True))
    assert t < 0.05 and a < np.deg2rad(1.0)
    t_full, a_full = error(MatchConfig(search_thinned=False))
    assert t_full > 0.2 or a_full > np.deg2rad(5.0)
