"""Branch-and-bound correlative search: the same optimum as scoring every pose of the finest grid, valid
bounds, distinct further candidates, and the real offsets it must find."""
import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.frontend.branch_bound import SearchGrids, branch_bound_search, headings, subsample
from rsm_graph.sim.scenes import scene_pair


def _exhaustive(grids, source, centre, window_xy, window_theta):
    """Every pose of the finest grid scored point by point: (scores (T, A, A), thetas, shifts)."""
    pts = subsample(np.asarray(source, dtype=float))
    thetas = headings(pts, centre[2], window_theta, grids.resolution)
    n = int(np.ceil(window_xy / grids.resolution))
    shifts = np.arange(-n, n + 1)
    pad = 2 * n + 1   # zeros around the field: a point off it scores nothing
    L = np.pad(grids.likelihood.astype(np.int64), pad)
    out = np.zeros((len(thetas), len(shifts), len(shifts)), dtype=np.int64)
    for t, th in enumerate(thetas):
        q = se2.transform_points([centre[0], centre[1], th], pts)
        cell = np.rint((q - grids.origin) / grids.resolution).astype(np.int64) + pad
        cell = cell[(cell[:, 0] >= n) & (cell[:, 0] < L.shape[0] - n) & (cell[:, 1] >= n) & (cell[:, 1] < L.shape[1] - n)]
        i = cell[:, 0][None, None, :] + shifts[:, None, None]
        j = cell[:, 1][None, None, :] + shifts[None, :, None]
        out[t] = L[i, j].sum(axis=2)
    return out, thetas, shifts


def _pose(centre, thetas, shifts, res, k):
    t, a, b = k
    return np.array([centre[0] + res * shifts[a], centre[1] + res * shifts[b], se2.wrap_angle(thetas[t])])


@pytest.mark.parametrize("scene,seed", [("room", 1), ("warehouse", 3), ("corridor", 2)])
def test_the_optimum_is_the_exhaustive_one_at_the_finest_resolution(scene, seed):
    pair = scene_pair(scene, seed, 0.0)
    centre = se2.compose(pair.true_pose, [0.35, -0.3, np.deg2rad(4)])
    grids = SearchGrids(pair.target, 0.05)
    window_xy, window_theta = 0.8, np.deg2rad(6)
    scores, thetas, shifts = _exhaustive(grids, pair.source, centre, window_xy, window_theta)
    res = branch_bound_search(pair.source, grids, centre, window_xy, window_theta)
    k = np.unravel_index(int(np.argmax(scores)), scores.shape)   # the first of equal scores, like the search
    np.testing.assert_allclose(res.pose, _pose(centre, thetas, shifts, 0.05, k), atol=1e-12)
    n_pts = len(subsample(np.asarray(pair.source, dtype=float)))
    assert res.score == pytest.approx(scores[k] / (n_pts * 65535), rel=1e-12)
    # a real optimum, not the window's centre: the search moved back to the truth (across a corridor:
    # along it, shifts are ambiguous)
    d = res.pose[:2] - pair.true_pose[:2]
    off = abs(d[0] * pair.axis[1] - d[1] * pair.axis[0]) if pair.axis is not None else np.hypot(*d)
    assert off < 0.1 and abs(se2.wrap_angle(res.pose[2] - pair.true_pose[2])) < np.deg2rad(1.0)


def test_further_candidates_are_the_best_poses_outside_the_boxes_of_the_earlier_ones():
    pair = scene_pair("corridor", 2, 0.0)   # a corridor: shifts along it score nearly as well
    centre = se2.compose(pair.true_pose, [0.3, 0.2, 0.0])
    grids = SearchGrids(pair.target, 0.05)
    scores, thetas, shifts = _exhaustive(grids, pair.source, centre, 0.8, np.deg2rad(4))
    res = branch_bound_search(pair.source, grids, centre, 0.8, np.deg2rad(4), candidates=3, min_ratio=0.5)
    assert len(res.candidates) >= 2
    free = np.ones(scores.shape, dtype=bool)
    T, A, B = np.meshgrid(np.arange(len(thetas)), np.arange(len(shifts)), np.arange(len(shifts)), indexing="ij")
    for pose, score in zip(res.candidates, res.candidate_scores):
        masked = np.where(free, scores, -1)
        k = np.unravel_index(int(np.argmax(masked)), scores.shape)
        np.testing.assert_allclose(pose, _pose(centre, thetas, shifts, 0.05, k), atol=1e-12)
        assert masked[k] >= 0.5 * scores.max()
        free &= ~((np.abs(T - k[0]) <= 8) & (np.abs(A - k[1]) <= 8) & (np.abs(B - k[2]) <= 8))
    assert list(res.candidate_scores) == sorted(res.candidate_scores, reverse=True)


def test_a_block_bound_is_at_least_every_score_in_the_block():
    pair = scene_pair("room", 2, 0.0)
    grids = SearchGrids(pair.target, 0.05)
    pts = subsample(np.asarray(pair.source, dtype=float))
    rng = np.random.default_rng(0)
    th = rng.uniform(-np.pi, np.pi, 5)
    ix, iy = grids.cells(pts, pair.true_pose[:2], th)
    for level in (1, 3, 5):
        size = 2 ** level
        t = rng.integers(0, 5, 40)
        a, b = rng.integers(-60, 60, 40), rng.integers(-60, 60, 40)
        bound = grids.sums(level, ix, iy, t, a, b)
        da, db = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
        for n in range(40):
            leaves = grids.sums(0, ix, iy, np.full(size * size, t[n]), a[n] + da.ravel(), b[n] + db.ravel())
            assert bound[n] >= leaves.max()


def test_recovers_a_30_degree_1_metre_offset_and_stays_in_its_window():
    pair = scene_pair("room", 1, 0.0)
    centre = se2.compose(pair.true_pose, [0.6, -0.8, np.deg2rad(30)])
    res = branch_bound_search(pair.source, SearchGrids(pair.target, 0.05), centre, 1.2, 0.6)
    e = se2.between(pair.true_pose, res.pose)
    assert np.hypot(e[0], e[1]) < 0.1 and abs(e[2]) < np.deg2rad(1.0) and 0.0 < res.score <= 1.0
    far = se2.compose(pair.true_pose, [3.0, 0.0, 0.0])   # truth outside a 0.5 m window
    pose = branch_bound_search(pair.source, SearchGrids(pair.target, 0.05), far, 0.5, 0.1).pose
    assert np.all(np.abs(pose[:2] - far[:2]) <= 0.5 + 1e-9) and abs(se2.wrap_angle(pose[2] - far[2])) <= 0.1 + 0.02
