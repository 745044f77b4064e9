"""Streaming odometry interpolation: the scalar SE(2) path equals se2.interpolate; order is preserved."""
from __future__ import annotations

import numpy as np

from rsm_graph.io._odom import OdomInterpolator
from rsm_graph.se2 import interpolate_one
from rsm_graph.se2 import interpolate


def test_scalar_interpolation_equals_se2_interpolate():
    rng = np.random.default_rng(0)
    for _ in range(500):
        a = rng.uniform(-5, 5, 3)
        b = a + rng.normal(0, [1.0, 1.0, 1.5])
        alpha = rng.uniform()
        assert np.allclose(interpolate_one(a, b, alpha), interpolate(a, b, alpha), atol=1e-12)
    # across the ±π seam the short way round is taken
    p = interpolate_one([0, 0, 3.1], [0, 0, -3.1], 0.5)
    assert abs(abs(p[2]) - np.pi) < 1e-9


def test_scans_released_in_order_once_odometry_passes_them():
    it = OdomInterpolator()
    assert it.add_scan(0.5, "s0") == []             # before any odometry: held
    out = it.add_odom(1.0, [1, 0, 0])
    assert [x for x, _ in out] == ["s0"] and np.allclose(out[0][1], [1, 0, 0])  # clamped to the first
    assert it.add_scan(1.5, "s1") == []
    assert it.add_scan(1.7, "s2") == []
    out = it.add_odom(2.0, [2, 0, 0])
    assert [x for x, _ in out] == ["s1", "s2"]
    assert np.allclose(out[0][1], [1.5, 0, 0]) and np.allclose(out[1][1], [1.7, 0, 0])
    # a scan whose stamp the odometry has already passed is answered at once
    assert np.allclose(it.add_scan(1.25, "late")[0][1], [1.25, 0, 0])
    assert it.add_scan(3.0, "s3") == []
    assert np.allclose(it.finish()[0][1], [2, 0, 0])  # after the last: the last pose


def test_no_odometry_at_all_gives_none():
    it = OdomInterpolator()
    it.add_scan(1.0, "a")
    assert it.finish() == [("a", None)]
