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


def _brute_scores(field, pts, centre, thetas, offsets):
    """Per pose and point: the clipped cell lookup the windowed scorer must reproduce exactly."""
    out = np.zeros((len(thetas), len(offsets), len(offsets)), dtype=np.float32)
    for t, th in enumerate(thetas):
        q = se2.transform_points([centre[0], centre[1], th], pts)
        ij = np.rint((q - field.origin) / field.res).astype(int)
        for a, da in enumerate(offsets):
            for b, db in enumerate(offsets):
                gx = np.clip(ij[:, 0] + da, 0, field.shape[0] - 1)
                gy = np.clip(ij[:, 1] + db, 0, field.shape[1] - 1)
                out[t, a, b] = field.L[gx, gy].mean()
    return out


def test_windowed_scores_equal_a_clipped_per_pose_lookup_even_off_the_field():
    from rsm_graph.frontend.correlative import _Field

    rng = np.random.default_rng(5)
    tgt = rng.uniform(-3, 3, (300, 2))
    field = _Field(tgt, tgt.min(axis=0), tgt.max(axis=0), 0.2)
    pts = rng.uniform(-6, 6, (80, 2))   # many land beyond the field, some only within a shift of it
    thetas = np.array([-0.4, 0.0, 0.3])
    for k in (0, 3, 12):
        offsets = np.arange(-k, k + 1)
        got = field.scores(pts, np.array([0.5, -0.7]), thetas, offsets)
        ref = _brute_scores(field, pts, np.array([0.5, -0.7]), thetas, offsets)
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-7)


def test_cached_fields_give_the_same_result_and_scores_are_reported_best_first():
    pair = scene_pair("room", 1, 0.0)
    centre = se2.compose(pair.true_pose, [0.3, -0.4, np.deg2rad(10)])
    tgt = np.array(pair.target, dtype=float)
    plain = correlative_search(pair.source, tgt, centre, 1.0, 0.3, 0.05)
    for _ in range(2):   # the second call reuses the fields built by the first
        cached = correlative_search(pair.source, tgt, centre, 1.0, 0.3, 0.05, cache=True)
        np.testing.assert_array_equal(cached.pose, plain.pose)
        assert cached.score == plain.score and cached.candidate_scores == plain.candidate_scores
    assert plain.candidate_scores[0] == plain.score
    assert list(plain.candidate_scores) == sorted(plain.candidate_scores, reverse=True)
