"""Voxel downsampling: one centroid per occupied cell, cells in lexicographic (x, y) order."""
import numpy as np

from rsm_graph.preprocess import voxel_downsample


def _brute_force(points, voxel):
    cells = {}
    for p in points:
        cells.setdefault(tuple(np.floor(p / voxel).astype(int)), []).append(p)
    return np.array([np.mean(cells[k], axis=0) for k in sorted(cells)])


def test_centroids_and_order_match_a_per_cell_brute_force():
    rng = np.random.default_rng(3)
    # negative and positive coordinates, clustered so that many cells hold several points
    pts = np.concatenate([rng.normal(scale=2.0, size=(400, 2)), rng.normal(loc=(-7, 3), scale=0.05, size=(200, 2))])
    out = voxel_downsample(pts, 0.1)
    ref = _brute_force(pts, 0.1)
    assert out.shape == ref.shape
    np.testing.assert_allclose(out, ref, atol=1e-12)


def test_single_point_zero_voxel_and_input_untouched():
    pts = np.array([[1.23, -4.56]])
    np.testing.assert_array_equal(voxel_downsample(pts, 0.05), pts)
    many = np.random.default_rng(0).uniform(-1, 1, size=(50, 2))
    copy = many.copy()
    assert voxel_downsample(many, 0.0) is many
    voxel_downsample(many, 0.2)
    np.testing.assert_array_equal(many, copy)
