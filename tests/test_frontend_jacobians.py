"""The analytic SE(2) Jacobians against finite differences of r(T ∘ Exp(ξ))."""
import numpy as np

from rsm_graph import se2
from rsm_graph.frontend.jacobians import build_rows, residuals, residuals_and_jacobian


def _rows(rng, n=12):
    tgt = rng.normal(size=(n, 2))
    ang = rng.uniform(-np.pi, np.pi, n)
    normals = np.c_[np.cos(ang), np.sin(ang)]
    use_line = rng.random(n) < 0.5
    idx = np.arange(n)
    return build_rows(idx, idx, tgt, normals, use_line), use_line


def test_jacobian_matches_finite_differences_of_right_perturbation():
    rng = np.random.default_rng(1)
    src = rng.normal(scale=3.0, size=(12, 2))
    rows, _ = _rows(rng)
    for pose in ([0.3, -1.2, 0.7], [2.0, 0.5, -2.9], [0.0, 0.0, 0.0]):
        pose = np.array(pose)
        _, jac = residuals_and_jacobian(pose, src, rows)
        num = np.zeros_like(jac)
        h = 1e-6
        for k in range(3):
            d = np.zeros(3)
            d[k] = h
            num[:, k] = (residuals(se2.compose(pose, se2.exp(d)), src, rows)
                         - residuals(se2.compose(pose, se2.exp(-d)), src, rows)) / (2 * h)
        np.testing.assert_allclose(jac, num, atol=1e-7)


def test_point_rows_expand_to_two_axes_and_line_rows_use_the_normal():
    rng = np.random.default_rng(2)
    rows, use_line = _rows(rng)
    assert len(rows.point) == use_line.sum() + 2 * (~use_line).sum()
    src = rng.normal(size=(12, 2))
    pose = np.array([0.1, 0.2, 0.3])
    r = residuals(pose, src, rows)
    moved = se2.transform_points(pose, src)
    k = np.flatnonzero(use_line)[0]
    line_row = np.flatnonzero(rows.point == k)
    assert len(line_row) == 1
    np.testing.assert_allclose(r[line_row[0]], rows.normal[line_row[0]] @ (moved[k] - rows.target[line_row[0]]))


def test_precomputed_moved_points_give_the_same_rows():
    rng = np.random.default_rng(3)
    src = rng.normal(scale=2.0, size=(12, 2))
    rows, _ = _rows(rng)
    pose = np.array([0.4, -0.2, 1.1])
    r1, j1 = residuals_and_jacobian(pose, src, rows)
    r2, j2 = residuals_and_jacobian(pose, src, rows, se2.transform_points(pose, src))
    np.testing.assert_allclose(r1, r2, atol=1e-12)
    np.testing.assert_allclose(j1, j2, atol=1e-12)
