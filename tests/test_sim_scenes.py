"""Scene generators: the true transform is right, movers are labelled, output is seeded."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from rsm_graph import se2
from rsm_graph.sim.scenes import KINDS, scene_pair, seed_scene


def test_seed_scene_matches_the_issue_description():
    s = seed_scene()
    np.testing.assert_allclose(s.true_pose, [0.35, -0.10, np.deg2rad(12.0)])
    static_s = se2.transform_points(s.true_pose, s.source[~s.source_moving])
    d, _ = cKDTree(s.target[~s.target_moving]).query(static_s)
    assert np.median(d) < 0.05          # same static world up to the 0.02 noise
    moved = se2.transform_points(s.true_pose, s.source[s.source_moving])
    assert np.linalg.norm(moved.mean(0) - s.target[s.target_moving].mean(0)) > 0.5   # the pedestrian moved


@pytest.mark.parametrize("kind", KINDS)
def test_true_pose_maps_static_source_returns_onto_the_target(kind):
    p = scene_pair(kind, 1, 0.0, noise=0.0, dropout=0.0)
    moved = se2.transform_points(p.true_pose, p.source)
    d, _ = cKDTree(p.target).query(moved)
    # noiseless ray casts of the same walls: the only gap is the beam spacing along the surface
    assert np.median(d) < 0.1


def test_mover_fraction_is_close_to_the_request_and_labels_are_movers():
    p = scene_pair("room", 4, 0.3)
    assert abs(p.mover_fraction - 0.3) < 0.08
    moved = se2.transform_points(p.true_pose, p.source)
    d, _ = cKDTree(p.target[~p.target_moving]).query(moved)
    # static returns lie on the static target structure far more often than mover returns do
    assert np.median(d[~p.source_moving]) < np.median(d[p.source_moving])


def test_same_seed_same_scene_and_corridor_axis_is_a_unit_vector():
    a, b = scene_pair("warehouse", 9, 0.2), scene_pair("warehouse", 9, 0.2)
    np.testing.assert_array_equal(a.source, b.source)
    np.testing.assert_array_equal(a.target, b.target)
    c = scene_pair("corridor", 2)
    assert c.axis is not None and np.isclose(np.linalg.norm(c.axis), 1.0)
    with pytest.raises(ValueError, match="unknown scene kind"):
        scene_pair("castle", 0)
