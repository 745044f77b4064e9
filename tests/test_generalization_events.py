"""The generalization benchmark's split of a map-scored log's jumps between the estimate and the odometry."""
from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from rsm_graph import se2
from rsm_graph.jumps import Jump

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from generalization import map_events  # noqa: E402


def _room():
    # an L-shaped room's walls, a point every 5 cm: the reference map's occupied cells
    t = np.arange(0.0, 1.0, 0.01)
    corners = np.array([[0, 0], [8, 0], [8, 3], [3, 3], [3, 6], [0, 6], [0, 0]], dtype=float)
    return np.vstack([a + np.outer(t, b - a) for a, b in zip(corners[:-1], corners[1:])])


def _scan_from(pose, walls):
    # the walls within 6 m, in the laser frame of ``pose`` (no occlusion: enough for a fit score)
    local = se2.transform_points(se2.inverse(pose), walls)
    local = local[np.hypot(local[:, 0], local[:, 1]) < 6.0]
    return SimpleNamespace(points=lambda: local)


def test_a_jump_the_reference_map_backs_is_the_odometrys_and_one_it_rejects_the_estimates():
    walls = _room()
    truth = np.array([[1.5, 1.5, 0.0], [2.0, 1.5, 0.3]])
    scans = [_scan_from(p, walls) for p in truth]
    wrong = se2.compose(truth[0], se2.compose(se2.between(truth[0], truth[1]), np.array([0.0, 0.0, 0.35])))
    jump = [Jump(0, 1, 1.0, 0.0, 20.0)]
    identity = {"alignment": [0.0, 0.0, 0.0], "mirrored": False}
    # the odometry turned 20° too far; the estimate is right: the reference map fits the estimate's scan
    events, odometrys = map_events(scans, truth, np.array([truth[0], wrong]), jump, walls, identity)
    assert events == [] and odometrys == jump
    # the estimate turned 20° too far against right odometry: the estimate's event
    events, odometrys = map_events(scans, np.array([truth[0], wrong]), truth, jump, walls, identity)
    assert events == jump and odometrys == []
    # the same through a rigid alignment of the run's frame to a mirrored reference
    to_ref = np.array([4.0, -2.0, 0.7])
    mirrored = walls * np.array([1.0, -1.0])
    run_walls = se2.transform_points(se2.inverse(to_ref), walls)
    run_truth = se2.compose(se2.inverse(to_ref), truth)
    scans = [_scan_from(p, run_walls) for p in run_truth]
    run_wrong = se2.compose(run_truth[0], se2.compose(se2.between(run_truth[0], run_truth[1]), np.array([0, 0, 0.35])))
    events, odometrys = map_events(scans, run_truth, np.array([run_truth[0], run_wrong]), jump, mirrored,
                                   {"alignment": list(to_ref), "mirrored": True})
    assert events == [] and odometrys == jump
