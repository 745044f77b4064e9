"""Loop-closure candidates and verification, and the pipeline's pose interpolation."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.backend.loop_closure import LoopClosureConfig, candidates, drift_covariance, verify
from rsm_graph.chi2 import mahalanobis2


def _circle(n=100, radius=5.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    poses = np.column_stack([radius * np.cos(t), radius * np.sin(t), se2.wrap_angle(t + np.pi / 2)])
    step = 2 * np.pi * radius / n
    return poses, np.arange(n) * step


def test_candidates_need_proximity_and_enough_path_between():
    poses, travelled = _circle()
    cfg = LoopClosureConfig(search_radius=1.0, min_travel=10.0, max_candidates=3)
    # the last pose is next to the first one, 31 m of path later
    c = candidates(99, poses, travelled, cfg, spacing=1)
    assert c and c[0] == 0
    assert all(np.hypot(*(poses[j, :2] - poses[99, :2])) <= 1.0 for j in c)
    assert all(travelled[99] - travelled[j] >= 10.0 for j in c)
    # halfway round the circle nothing old is near
    assert candidates(50, poses, travelled, cfg) == []
    # neighbours along the path are never candidates, however close
    assert candidates(99, poses, travelled, LoopClosureConfig(search_radius=1.0, min_travel=40.0)) == []


def test_candidates_are_nearest_first_and_spaced():
    poses, travelled = _circle(n=400)
    cfg = LoopClosureConfig(search_radius=2.0, min_travel=10.0, max_candidates=3)
    c = candidates(399, poses, travelled, cfg, spacing=5)
    d = [np.hypot(*(poses[j, :2] - poses[399, :2])) for j in c]
    assert d == sorted(d) and len(c) == 3
    assert min(abs(a - b) for a in c for b in c if a != b) >= 5


def test_candidates_set_aside_skip_failed_places_and_move_on_to_the_next_nearest():
    poses, travelled = _circle(n=400)
    cfg = LoopClosureConfig(search_radius=2.0, min_travel=10.0, max_candidates=2)
    first = candidates(399, poses, travelled, cfg, spacing=5)
    again = candidates(399, poses, travelled, cfg, spacing=5, set_aside=set(first))
    assert len(again) == 2 and not set(again) & set(first)
    # a whole neighbourhood (``spacing`` keyframes) of a failed candidate is set aside, not only itself
    assert min(abs(a - b) for a in again for b in first) >= 5
    d = lambda js: [np.hypot(*(poses[j, :2] - poses[399, :2])) for j in js]  # noqa: E731
    assert min(d(again)) >= max(d(first)) - 1e-9  # the next-nearest places, not arbitrary ones


def test_the_loop_closer_sets_failed_candidates_aside_for_retry_after_metres(monkeypatch):
    """The loop closer remembers failed candidates and forgets them after ``retry_after`` metres of path."""
    import rsm_graph.backend.loop_closure as loop_closure
    from rsm_graph.graph import PoseGraph
    from rsm_graph.config import load_config
    from rsm_graph.pipeline import loop_closer

    cfg = load_config(overrides={"loop_closure": {"retry_after": 3.0}})
    closer = loop_closer(SimpleNamespace(graph=PoseGraph(), map_keyframes=5), cfg)
    seen = []
    monkeypatch.setattr(loop_closure, "candidates", lambda *a, **k: seen.append(dict(k["set_aside"])) or [])
    monkeypatch.setattr(loop_closure, "search_extent", lambda *a: (4.0, 1.5))
    keyframes = SimpleNamespace(poses=[np.zeros(3)] * 40, travelled=[0.3 * n for n in range(40)])
    closer.set_aside = {3: 8.0, 7: 10.5}  # failed when the path was 8.0 m and 10.5 m long
    assert closer.search(39, keyframes) is None  # here, 11.7 m: 3 failed 3.7 m ago and is a candidate again
    assert seen == [{7: 10.5}]


def _match(pose, cov=np.diag([1e-4, 1e-4, 1e-5]), inlier=0.9, converged=True, degenerate=False):
    return SimpleNamespace(pose=np.asarray(pose, dtype=float), covariance=cov, inlier_ratio=inlier,
                           converged=converged, degenerate=degenerate)


def test_verify_accepts_consistent_and_gates_inconsistent_matches():
    cfg = LoopClosureConfig(min_inlier_ratio=0.6, drift_per_m=0.01, drift_deg_per_m=0.1, gate_probability=0.99)
    pred = np.array([1.0, 0.5, 0.2])
    assert verify(_match(pred + [0.05, 0.0, 0.0]), pred, 20.0, cfg).accepted
    far = verify(_match(pred + [1.5, 0.0, 0.0]), pred, 20.0, cfg)
    assert not far.accepted and "gate" in far.reason and far.chi2 > 11.3
    assert not verify(_match(pred, inlier=0.3), pred, 20.0, cfg).accepted
    assert not verify(_match(pred, converged=False), pred, 20.0, cfg).accepted
    assert not verify(_match(pred, degenerate=True), pred, 20.0, cfg).accepted
    # the gate widens with the path length the drift could accumulate over
    assert verify(_match(pred + [1.5, 0.0, 0.0]), pred, 500.0, cfg).accepted


def test_mahalanobis_uses_x_y_theta_order():
    cov = np.diag([0.1 ** 2, 0.2 ** 2, 0.05 ** 2])
    assert mahalanobis2([0, 0, 0], [0.1, 0, 0], cov) == pytest.approx(1.0)
    assert mahalanobis2([0, 0, 0], [0, 0.2, 0], cov) == pytest.approx(1.0)
    assert mahalanobis2([0, 0, 0], [0, 0, 0.05], cov) == pytest.approx(1.0)
    assert np.allclose(np.diag(drift_covariance(10.0, LoopClosureConfig(drift_per_m=0.01, drift_deg_per_m=1.0))),
                       [0.01, 0.01, np.radians(10.0) ** 2])


def test_degenerate_loop_is_rejected_or_kept_only_across_its_weak_direction():
    cfg = LoopClosureConfig(min_inlier_ratio=0.6, drift_per_m=0.01, drift_deg_per_m=0.1)
    pred = np.array([1.0, 0.0, 0.0])
    m = _match(pred + [0.8, 0.0, 0.0], degenerate=True)  # wrong along the corridor (x) only
    m.weak_direction = np.array([1.0, 0.0, 0.0])
    assert not verify(m, pred, 20.0, cfg).accepted
    kept = verify(m, pred, 20.0, cfg, degenerate_sigma=1.0)
    assert kept.accepted
    assert kept.covariance[0, 0] == pytest.approx(1e-4 + 1.0)
    assert kept.covariance[1, 1] == pytest.approx(1e-4) and kept.covariance[2, 2] == pytest.approx(1e-5)
    m.pose = np.array([1.0, 1.2, 0.0])  # 6 drift sigmas across the corridor: still gated
    assert not verify(m, pred, 20.0, cfg, degenerate_sigma=1.0).accepted


def test_search_extent_grows_with_unanchored_path_up_to_its_caps():
    from rsm_graph.backend.loop_closure import search_extent

    cfg = LoopClosureConfig(search_radius=4.0, search_window_xy=1.5, drift_per_m=0.05,
                            max_search_radius=10.0, max_search_window_xy=4.0)
    assert search_extent(0.0, cfg) == (4.0, 1.5)
    r, w = search_extent(20.0, cfg)  # 3 sigma = 3 m
    assert r == pytest.approx(7.0) and w == pytest.approx(3.0)
    assert search_extent(1000.0, cfg) == (10.0, 4.0)
    poses, travelled = _circle()
    shifted = poses.copy()
    shifted[99, :2] += [3.0, 0.0]  # the estimate drifted 3 m: out of the base radius, inside the grown one
    assert candidates(99, shifted, travelled, LoopClosureConfig(search_radius=1.0, min_travel=10.0)) == []
    assert candidates(99, shifted, travelled, LoopClosureConfig(search_radius=1.0, min_travel=10.0), radius=4.5)
