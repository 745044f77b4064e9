"""Kernel weights against ψ(s)/s numerically, Huber convexity, the MAD scale."""
import numpy as np
import pytest

from rsm_graph.frontend import kernels

ROBUST = ("l2", "huber", "tukey", "cauchy", "geman_mcclure")


@pytest.mark.parametrize("kernel", ROBUST)
def test_weight_is_numerical_psi_over_s(kernel):
    c = kernels.DEFAULT_K[kernel]
    s = np.r_[-7.3, -3.1, -1.2, -0.4, 0.3, 0.9, 1.5, 2.2, 4.0, 6.5]
    h = 1e-6
    psi_num = (kernels.rho(kernel, s + h, c) - kernels.rho(kernel, s - h, c)) / (2 * h)
    np.testing.assert_allclose(kernels.psi(kernel, s, c), psi_num, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(kernels.weight(kernel, s, c), psi_num / s, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("kernel", ROBUST)
def test_dpsi_is_numerical_derivative_of_psi(kernel):
    c = kernels.DEFAULT_K[kernel]
    s = np.r_[-7.3, -3.1, -1.2, -0.4, 0.3, 0.9, 1.5, 2.2, 4.0, 6.5]   # away from Huber/Tukey's kinks
    h = 1e-6
    num = (kernels.psi(kernel, s + h, c) - kernels.psi(kernel, s - h, c)) / (2 * h)
    np.testing.assert_allclose(kernels.dpsi(kernel, s, c), num, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("kernel", ROBUST)
def test_weight_at_zero_is_the_limit(kernel):
    c = kernels.DEFAULT_K[kernel]
    assert kernels.weight(kernel, 0.0, c) == pytest.approx(kernels.weight(kernel, 1e-8, c))
    assert kernels.weight(kernel, 0.0, c) == pytest.approx(1.0)


def test_huber_is_convex_and_redescenders_are_not():
    s = np.linspace(-8, 8, 2001)
    second = np.diff(kernels.rho("huber", s, 1.345), 2)
    assert (second >= -1e-12).all()
    # Tukey's loss flattens out: its second difference goes negative beyond the inflection
    assert (np.diff(kernels.rho("tukey", s, 4.685), 2) < -1e-9).any()


def test_tukey_rejects_beyond_c():
    assert kernels.weight("tukey", 4.7, 4.685) == 0.0
    assert kernels.weight("tukey", 4.6, 4.685) > 0.0


def test_mad_sigma_is_consistent_for_gaussians():
    r = np.random.default_rng(0).normal(0, 0.03, 200_000)
    assert kernels.mad_sigma(r) == pytest.approx(0.03, rel=0.01)
    assert kernels.mad_sigma(np.zeros(10), floor=0.002) == 0.002


def test_unknown_kernel_raises():
    with pytest.raises(ValueError, match="unknown kernel"):
        kernels.weight("welsch", 1.0, 1.0)
