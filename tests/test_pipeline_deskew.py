"""De-skewing end to end: a laser that turns during its sweep biases every rotation it measures, and
the heading drifts; with the sweep duration known the pipeline removes the bias."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph.io.scan import make_scan
from rsm_graph.config import load_config
from rsm_graph.pipeline import run_scans
from rsm_graph.sim.geometry import box_segments, raycast

OMEGA = 1.0       # rad/s, turning in place
SWEEP = 0.05      # s from the first to the last beam
RATE = 10.0       # scans per second
BEAMS = np.radians(np.linspace(-90, 90, 181))


def _room():
    return np.vstack([box_segments(0.3, -0.2, 9.0, 6.0), box_segments(2.0, 1.2, 0.8, 0.5, 0.3),
                      box_segments(-2.5, -1.5, 0.6, 1.2, -0.2), box_segments(-1.0, 2.0, 0.4, 0.4)])


def _turning_log(n_scans: int):
    """Scans stamped at mid-sweep; beam i is cast at the heading of its own instant."""
    seg = _room()
    scans = []
    for k in range(n_scans):
        t = k / RATE
        times = SWEEP * (np.arange(len(BEAMS)) / (len(BEAMS) - 1) - 0.5)
        ranges, _ = raycast((0.0, 0.0), OMEGA * (t + times) + BEAMS, segments=seg, max_range=30.0)
        scans.append(make_scan(t, np.where(np.isfinite(ranges), ranges, 30.0), BEAMS[0], BEAMS[1] - BEAMS[0],
                               0.1, 30.0, odom=(0.0, 0.0, OMEGA * t)))
    return scans


def _heading_error(config) -> float:
    scans = _turning_log(64)  # 6.3 s: a full turn
    res = run_scans(scans, config)
    est = np.unwrap(res.poses[:, 2])
    return float(np.degrees(abs(est[-1] - est[0] - OMEGA * scans[-1].stamp)))


@pytest.fixture(scope="module")
def configs():
    base = {"loop_closure": {"enabled": False}}
    return (load_config(overrides={**base, "sensor": {"scan_duration": 0.0}}),
            load_config(overrides={**base, "sensor": {"scan_duration": SWEEP}}))


def test_known_sweep_duration_removes_the_turning_bias(configs):
    skewed, deskewed = (_heading_error(c) for c in configs)
    # expected bias of the skewed scans: ω·sweep / field of view (π) of every turn, 1.6 % of 360° ≈ 5.7°
    assert skewed > 2.0, skewed
    assert deskewed < 0.25 * skewed, (skewed, deskewed)
