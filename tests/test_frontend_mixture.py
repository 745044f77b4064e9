"""EM mixture: responsibilities against the formula, the M step, and outlier rejection in a match."""
import numpy as np
import pytest

from rsm_graph import MatchConfig, match_scans, se2
from rsm_graph.frontend import mixture
from rsm_graph.sim.scenes import seed_scene


def test_responsibilities_match_the_formula_by_hand():
    sigma2, pi, gate = 0.02 ** 2, 0.7, 0.5
    m = np.array([0.0, 0.01, 0.05, 0.3])
    dim = np.array([1, 1, 2, 2])
    by_hand = []
    for mi, d in zip(m, dim):
        g = np.exp(-mi ** 2 / (2 * sigma2)) / (2 * np.pi * sigma2) ** (d / 2)
        u = 1 / (2 * gate) if d == 1 else 1 / (np.pi * gate ** 2)
        by_hand.append(pi * g / (pi * g + (1 - pi) * u))
    np.testing.assert_allclose(mixture.responsibilities(m, dim, sigma2, pi, gate), by_hand, rtol=1e-12)


def test_m_step_recovers_sigma_and_pi_from_samples():
    rng = np.random.default_rng(0)
    inl = np.abs(rng.normal(0, 0.03, 8000))
    out = rng.uniform(0, 0.5, 2000)
    m = np.r_[inl, out]
    dim = np.ones(len(m), dtype=int)
    sigma2, pi = 0.05 ** 2, 0.5
    for _ in range(50):
        gamma = mixture.responsibilities(m, dim, sigma2, pi, 0.5)
        sigma2, pi = mixture.m_step(m, dim, gamma, 1e-4)
    assert np.sqrt(sigma2) == pytest.approx(0.03, rel=0.05)
    assert pi == pytest.approx(0.8, abs=0.03)


def test_em_kernel_downweights_the_pedestrian():
    s = seed_scene()
    r = match_scans(s.source, s.target, None, MatchConfig(kernel="em"))
    e = se2.between(s.true_pose, r.pose_vector())
    assert np.hypot(e[0], e[1]) < 0.01
    assert r.weights[s.source_moving].mean() < 0.2 * r.weights[~s.source_moving].mean()
