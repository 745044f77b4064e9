"""PersistenceFilter: the LRT against a hand computation, hits/misses from free space, weights."""
import numpy as np
import pytest

from rsm_graph import PersistenceFilter
from rsm_graph.frontend.config import PersistenceConfig
from rsm_graph.frontend.persistence import log_likelihood_ratio


def test_llr_matches_a_hand_computation():
    p_s, p_d = 0.85, 0.2
    by_hand = 3 * np.log(0.85 / 0.2) + 2 * np.log(0.15 / 0.8)
    assert log_likelihood_ratio(3, 2, p_s, p_d) == pytest.approx(by_hand)
    assert log_likelihood_ratio(0, 0, p_s, p_d) == 0.0


def _wall(x0=4.0):
    ys = np.linspace(-3, 3, 121)
    return np.c_[np.full_like(ys, x0), ys]


def test_static_points_persist_and_a_new_object_in_free_space_is_dynamic():
    cfg = PersistenceConfig(window=3)
    pf = PersistenceFilter(cfg)
    wall = _wall()
    for k in range(3):
        pf.update(wall, (0.05 * k, 0.0, 0.0))           # the robot creeps forward, wall fixed in the world
    person = np.c_[np.full(5, 2.0), np.linspace(-0.1, 0.1, 5)]  # 2 m away, where beams used to pass
    pose = (0.15, 0.0, 0.0)
    cur = np.r_[wall - [0.15, 0.0], person]
    res = pf.evaluate(cur, pose)
    n = len(wall)
    assert (res.hits[:n] == 3).mean() > 0.95
    assert (res.misses[n:] == 3).all() and (res.hits[n:] == 0).all()
    assert not res.dynamic[:n].any() and res.dynamic[n:].all()
    expected = log_likelihood_ratio(0, 3, cfg.p_static, cfg.p_dynamic)
    np.testing.assert_allclose(res.llr[n:], expected)
    assert res.weights[n:].max() < 0.05 and res.weights[:n].min() > 0.95
    np.testing.assert_allclose(res.kappa[:n][res.hits[:n] == 3], 1.0)


def test_points_behind_previous_returns_are_not_evidence():
    pf = PersistenceFilter(PersistenceConfig(window=2))
    pf.update(_wall(4.0), (0.0, 0.0, 0.0))
    behind = np.c_[np.full(3, 6.0), [-0.5, 0.0, 0.5]]   # occluded by the wall in the previous scan
    res = pf.evaluate(behind, (0.0, 0.0, 0.0))
    assert (res.hits == 0).all() and (res.misses == 0).all()
    assert np.isnan(res.kappa).all() and not res.dynamic.any()
    assert res.weights == pytest.approx(0.5)


def test_window_keeps_only_the_last_scans_and_inputs_are_copied():
    pf = PersistenceFilter(PersistenceConfig(window=2))
    wall = _wall()
    for k in range(4):
        pf.update(wall, (0.0, 0.0, 0.0))
    assert len(pf) == 2
    before = wall.copy()
    wall[:] = 0.0
    res = pf.evaluate(before, (0.0, 0.0, 0.0))
    assert (res.hits == 2).all()


def test_bad_config_and_input():
    with pytest.raises(ValueError, match="p_dynamic"):
        PersistenceConfig(p_static=0.3, p_dynamic=0.5)
    with pytest.raises(ValueError, match="points"):
        PersistenceFilter().evaluate(np.zeros((3, 3)), (0, 0, 0))


def test_a_beam_passing_beside_a_body_edge_is_no_miss():
    # the previous scan: a box up to bearing 0 at 3 m, a far wall at 8 m beyond its edge
    k = np.arange(-50, 51)
    bearings = 0.01 * k
    ranges = np.where(k <= 0, 3.0, 8.0)
    pf = PersistenceFilter(PersistenceConfig(window=1, radius=0.015))
    pf.update(np.c_[ranges * np.cos(bearings), ranges * np.sin(bearings)], (0.0, 0.0, 0.0))
    # at the box's edge (its nearest previous beam, 0.01 rad on, passed beside it) and 2.5 beams further
    # out (both neighbouring beams passed through: free space then)
    b = np.array([0.006, 0.025])
    res = pf.evaluate(np.c_[3.0 * np.cos(b), 3.0 * np.sin(b)], (0.0, 0.0, 0.0))
    assert (res.hits == 0).all()
    assert res.misses.tolist() == [0, 1]
