"""Voxel downsampling: one centroid per occupied cell, cells in lexicographic (x, y) order."""
import numpy as np

from rsm_graph.tracking.preprocess import voxel_downsample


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


def _swept_scan(world_points, velocity, duration):
    """Points of a world seen by a laser that moves with ``velocity`` during its sweep: beam i, taken at
    time t_i ∈ [−d/2, d/2] (mid-sweep = 0), measures world point i from the pose Exp(ξ t_i)."""
    from rsm_graph import se2

    n = len(world_points)
    times = duration * (np.arange(n) / (n - 1) - 0.5)
    poses = se2.exp(np.outer(times, velocity))
    return np.array([se2.transform_points(se2.inverse(p), q[None])[0] for p, q in zip(poses, world_points)]), times


def test_deskew_undoes_a_rotation_during_the_sweep_exactly():
    from rsm_graph.tracking.preprocess import deskew

    rng = np.random.default_rng(1)
    world = rng.uniform(-8, 8, size=(181, 2))
    swept, times = _swept_scan(world, (0.0, 0.0, 1.2), 0.05)
    assert np.max(np.linalg.norm(swept - world, axis=1)) > 0.02  # the sweep distorts the scan
    np.testing.assert_allclose(deskew(swept, times, (0.0, 0.0, 1.2)), world, atol=1e-12)


def test_deskew_with_translation_is_first_order_accurate():
    from rsm_graph.tracking.preprocess import deskew

    world = np.random.default_rng(2).uniform(-8, 8, size=(181, 2))
    swept, times = _swept_scan(world, (1.5, -0.3, 0.8), 0.03)
    err = np.linalg.norm(deskew(swept, times, (1.5, -0.3, 0.8)) - world, axis=1)
    raw = np.linalg.norm(swept - world, axis=1)
    # residual ~ |ω t| |v t| / 2 for t ≤ 15 ms: well under a millimetre
    assert err.max() < 2e-4 and raw.max() > 50 * err.max()


def test_scan_points_deskews_to_mid_sweep():
    from rsm_graph.io.scan import make_scan
    from rsm_graph.tracking.preprocess import PreprocessConfig, deskew

    ranges = np.linspace(2.0, 6.0, 11)
    scan = make_scan(0.0, ranges, -np.pi / 2, np.pi / 10, 0.1, 30.0)
    cfg = PreprocessConfig()
    from rsm_graph.tracking.preprocess import scan_points as plain
    still = plain(scan, cfg)
    moved = plain(scan, cfg, velocity=(0.0, 0.0, 2.0), duration=0.1)
    # first beam at −50 ms, the middle beam at 0 (unchanged), the last at +50 ms
    np.testing.assert_allclose(moved[5], still[5], atol=1e-12)
    np.testing.assert_allclose(moved, deskew(still, np.linspace(-0.05, 0.05, 11), (0.0, 0.0, 2.0)), atol=1e-12)
    np.testing.assert_array_equal(plain(scan, cfg, velocity=(0.0, 0.0, 2.0), duration=0.0), still)
