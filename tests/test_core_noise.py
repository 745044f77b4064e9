"""Noise models: covariance order (x, y, θ) through a real GTSAM factor, and the kernel factory."""
import gtsam
import numpy as np
import pytest

from rsm_graph.backend import noise


def _factor_error_vector(model, delta):
    """Whitened error of a BetweenFactorPose2 whose estimate is off by `delta` (right-perturbation)."""
    k1, k2 = 1, 2
    meas = gtsam.Pose2(1.0, 0.5, 0.3)
    f = gtsam.BetweenFactorPose2(k1, k2, meas, model)
    v = gtsam.Values()
    v.insert(k1, gtsam.Pose2(0, 0, 0))
    v.insert(k2, meas.retract(np.asarray(delta, float)))
    return f.whitenedError(v)


def test_covariance_is_in_x_y_theta_order():
    sx, sy, st = 0.1, 0.02, 0.005
    model = noise.gaussian(np.diag([sx**2, sy**2, st**2]))
    for axis, sigma in enumerate([sx, sy, st]):
        d = np.zeros(3)
        d[axis] = 1e-3
        w = _factor_error_vector(model, d)
        assert abs(w[axis]) == pytest.approx(1e-3 / sigma, rel=1e-6)
        assert np.allclose(np.delete(w, axis), 0, atol=1e-9)


def test_gaussian_rejects_bad_matrices():
    with pytest.raises(ValueError, match="finite"):
        noise.gaussian(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="positive definite"):
        noise.gaussian(np.diag([1.0, 1.0, -1.0]))


@pytest.mark.parametrize("kernel", [k for k in noise.KERNELS if k != "none"])
def test_robust_models_downweight_large_residuals(kernel):
    base = noise.gaussian(np.eye(3) * 0.01)
    model = noise.robust(base, kernel)
    est = model.robust() if hasattr(model, "robust") else None
    assert est is not None
    small, large = est.weight(0.1), est.weight(50.0)
    assert small == pytest.approx(1.0, abs=0.05)
    assert large < 0.2


def test_none_and_l2_return_the_plain_gaussian():
    base = noise.gaussian(np.eye(3))
    assert noise.robust(base, "none") is base
    assert noise.robust(base, "l2") is base
    with pytest.raises(ValueError, match="valid kernels"):
        noise.mestimator("bogus")
