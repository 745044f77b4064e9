"""The χ²(3) gates and the Mahalanobis norm every SE(2) consistency check shares."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2 as scipy_chi2

from rsm_graph import chi2, se2


@pytest.mark.parametrize("p", sorted(chi2.QUANTILES))
def test_quantiles_are_those_of_chi2_with_three_degrees_of_freedom(p):
    assert chi2.quantile(p) == pytest.approx(scipy_chi2.ppf(p, 3), rel=1e-12)


def test_an_untabulated_probability_is_an_error():
    with pytest.raises(ValueError, match="must be one of"):
        chi2.quantile(0.98)


def test_mahalanobis_norm_of_an_se2_error_and_its_batched_information_form_agree():
    rng = np.random.default_rng(4)
    ref = rng.normal(size=(5, 3))
    pose = se2.compose(ref, rng.normal(scale=0.3, size=(5, 3)))
    a = rng.normal(size=(5, 3, 3))
    cov = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(3)
    single = [chi2.mahalanobis2(r, p, c) for r, p, c in zip(ref, pose, cov)]
    batched = chi2.mahalanobis2_information(ref, pose, np.linalg.inv(cov))
    np.testing.assert_allclose(batched, single, rtol=1e-10)
    # the error is Log(reference⁻¹ ∘ pose): a pure rotation of the pose by δ is δ²/σ_θ² whatever the frame
    r = np.array([1.0, -2.0, 0.7])
    assert chi2.mahalanobis2(r, se2.compose(r, [0.0, 0.0, 0.05]), np.diag([1.0, 1.0, 0.05 ** 2])) == \
        pytest.approx(1.0)
