"""The tracker's choice among initial guesses, and the local map it matches new keyframes against."""
from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.config import load_config
from rsm_graph.pipeline import run_pipeline, run_scans
from rsm_graph.tracking.motion import MotionPrior
from rsm_graph.tracking.tracker import Tracker, best_match
from rsm_graph.tracking.trajectory import odometry_interpolate


def _fake_match(theta: float, inlier_ratio: float):
    return SimpleNamespace(pose=np.array([0.0, 0.0, theta]), covariance=np.eye(3) * 1e-4,
                           inlier_ratio=inlier_ratio, degenerate=False, weak_direction=None, converged=True)


def _matcher_with(outcomes):
    """A matcher that returns ``outcomes[k]`` for the k-th guess it is started from, and those guesses."""
    calls = []

    def match(guess):
        calls.append(np.asarray(guess, dtype=float))
        return outcomes[len(calls) - 1]

    return match, calls


def _best_match(outcomes, guesses):
    match, calls = _matcher_with(outcomes)
    return best_match(guesses, match, load_config()), calls


def test_a_far_second_guess_is_matched_even_after_a_good_match_and_the_better_one_wins():
    # wheel odometry jumped: its guess (first) lands on a wrong alignment 90° off with a passable inlier
    # ratio; the constant-velocity guess (second) is 1.5 rad away and finds the right one
    (match, decision), calls = _best_match([_fake_match(np.pi / 2, 0.55), _fake_match(0.02, 0.8)],
                                           [np.array([0.0, 0.0, 1.5]), np.zeros(3)])
    assert len(calls) == 2
    assert decision.action == "keep" and match.pose[2] == pytest.approx(0.02)


def test_the_first_match_is_kept_when_it_is_better_than_the_far_guess():
    (match, _), calls = _best_match([_fake_match(0.01, 0.8), _fake_match(1.2, 0.6)],
                                    [np.zeros(3), np.array([0.0, 0.0, 1.2])])
    assert len(calls) == 2
    assert match.pose[2] == pytest.approx(0.01)


def test_a_guess_the_good_match_already_covers_is_not_matched_again():
    # auto_max_correction is (0.3 m, 0.1 rad): a second guess 0.04 rad from the match ends in the same place
    (match, _), calls = _best_match([_fake_match(0.01, 0.8), _fake_match(0.0, 0.9)],
                                    [np.zeros(3), np.array([0.1, 0.0, 0.05])])
    assert len(calls) == 1
    assert match.inlier_ratio == 0.8


def test_after_a_weak_first_match_the_second_guess_is_matched():
    (match, decision), calls = _best_match([_fake_match(0.0, 0.3), _fake_match(0.01, 0.7)],
                                           [np.zeros(3), np.array([0.01, 0.0, 0.0])])
    assert len(calls) == 2 and decision.action == "keep" and match.inlier_ratio == 0.7


def _recording_matcher(outcomes):
    calls = []

    def match(guess, initial_search=None):
        calls.append((np.asarray(guess, dtype=float), initial_search))
        return outcomes[min(len(calls), len(outcomes)) - 1]

    return match, calls


def test_the_fallback_guess_is_searched_only_when_every_match_from_the_guesses_failed():
    # the odometry's guess (0.9 rad off) finds nothing the edge policy keeps; the robot's last motion
    # repeated (the fallback) finds the scan; a match far from a tight odometry prior must then overrule it
    cfg = load_config()
    prior, prior_cov = np.array([0.0, 0.0, 0.9]), np.diag([1e-4, 1e-4, 1e-3])
    failed, found = _fake_match(0.7, 0.3), _fake_match(0.0, 0.9)
    match, calls = _recording_matcher([failed, found, failed])
    m, decision = best_match([prior], match, cfg, prior, prior_cov, fallback=np.zeros(3))
    assert calls[1][1] == "always" and np.allclose(calls[1][0], 0.0)
    assert decision.action == "keep" and m is found
    # a kept match from the guesses: the fallback is not matched
    match, calls = _recording_matcher([_fake_match(0.9, 0.8)])
    best_match([prior], match, cfg, prior, prior_cov, fallback=np.zeros(3))
    assert len(calls) == 1


@pytest.fixture(scope="module")
def office_log(tmp_path_factory):
    from rsm_graph.sim.simulate import SimConfig, simulate
    from rsm_graph.sim.world import load_world

    _, paths = simulate(load_world("office"), SimConfig(duration=30.0, movers=False), seed=3,
                        out_dir=tmp_path_factory.mktemp("office"), name="o")
    return paths["log"]


@pytest.mark.parametrize("loops, expected", [(False, 12), (True, 3)])
def test_the_local_map_is_long_only_without_loop_closures(office_log, monkeypatch, loops, expected):
    sizes = []
    original = Tracker.local_map

    def recording(self, indices, frame):
        if frame == indices[-1]:  # a map behind the newest keyframe (a loop target is centred on an old one)
            sizes.append(len(indices))
        return original(self, indices, frame)

    monkeypatch.setattr(Tracker, "local_map", recording)
    cfg = load_config(overrides={"submap": {"keyframes": 3, "keyframes_without_loops": 12},
                                 "loop_closure": {"enabled": loops}, "output": {"map": False, "png": False}})
    res = run_pipeline(office_log, cfg, progress=False)
    assert res.report.keyframes > 20
    # the sequential target (and, with loops, the loop source) holds the last `expected` keyframes
    assert max(sizes) == expected
    assert sizes[:expected] == list(range(1, expected + 1))


def test_open_loop_the_long_local_map_bounds_fr079_drift(shared_data, repo_root):
    """fr079's first 430 s with loop closures off: matching each keyframe against the last 50 keyframes
    instead of the last 5 almost halves the relation error (0.066 → 0.036 m when written)."""
    from rsm_graph.io.relations import read_relations
    from rsm_graph.io.scans import read_scans
    from rsm_graph.metrics import relation_error

    folder = shared_data / "radish" / "fr079"
    rel = read_relations(folder / "fr079.relations")
    errors = {}
    for n in (5, 50):
        cfg = load_config(repo_root / "configs" / "fr079.yaml",
                          {"loop_closure": {"enabled": False}, "submap": {"keyframes_without_loops": n}})
        scans = itertools.islice(read_scans(folder / "fr079.orig.bag"), 2000)
        res = run_scans(scans, cfg)
        errors[n] = relation_error(res.stamps, res.poses, rel)
    assert errors[50].n_used == errors[5].n_used > 500
    assert errors[50].trans_mean < 0.75 * errors[5].trans_mean, errors
    assert errors[50].rot_mean_deg < 0.75 * errors[5].rot_mean_deg, errors


def test_merge_maps_each_keyframe_through_its_own_pose():
    from rsm_graph.tracking.submap import merge

    pts = [np.array([[1.0, 0.0], [2.0, 0.5]]), np.array([[0.0, 1.0]]), np.array([[3.0, -1.0], [1.0, 1.0]])]
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, np.pi / 2], [-1.0, 0.5, -0.3]])
    frame = np.array([0.5, -0.5, 0.7])
    expected = np.concatenate([se2.transform_points(se2.between(frame, p), q) for q, p in zip(pts, poses)])
    np.testing.assert_allclose(merge(pts, poses, frame, 0.0), expected, atol=1e-12)
    # keyframe 1 at (1, 2) facing +y sees its point 1 m ahead, to its left: world (0, 2)
    world = merge(pts, poses, np.zeros(3), 0.0)
    np.testing.assert_allclose(world[2], [0.0, 2.0], atol=1e-12)
    assert merge([], np.zeros((0, 3)), frame, 0.05).shape == (0, 2)


KEYFRAME_POSES = [np.zeros(3)]  # keyframe 0 at the origin


def _prior_after_two_scans(t0: float, t1: float) -> MotionPrior:
    """The last two scans at t0 and t1 on keyframe 0, 0.1 m apart along x; odometry agrees."""
    prior = MotionPrior()
    prior.remember(t0, 0, np.zeros(3))
    prior.remember(t1, 0, np.array([0.1, 0.0, 0.0]))
    prior.prev_odom = np.array([0.1, 0.0, 0.0])
    return prior


@pytest.mark.parametrize("t0, t1, stamp, with_cv", [
    (0.0, 0.1, 0.2, True),     # a 10 Hz log: the constant-velocity guess is offered
    (0.0, 1.5, 3.0, False),    # keyframe-only log, scans 1.5 s apart
    (5.0, 5.0, 5.0, False),    # no clock (every stamp the same)
])
def test_constant_velocity_guess_only_across_short_intervals(t0, t1, stamp, with_cv):
    prior = _prior_after_two_scans(t0, t1)
    odom = np.array([0.25, 0.0, 0.0])  # odometry says 0.15 m since the last scan
    guesses = prior.guesses(stamp, odom, odom, KEYFRAME_POSES)
    np.testing.assert_allclose(guesses[0], [0.25, 0.0, 0.0], atol=1e-12)
    cv = [g for g in guesses if np.allclose(g, [0.2, 0.0, 0.0])]  # one more 0.1 m step
    assert bool(cv) == with_cv, guesses


def test_without_odometry_the_constant_velocity_guess_stays_even_without_a_clock():
    prior = _prior_after_two_scans(5.0, 5.0)
    prior.prev_odom = None
    guesses = prior.guesses(5.0, None, None, KEYFRAME_POSES)
    np.testing.assert_allclose(guesses[0], [0.2, 0.0, 0.0], atol=1e-12)


def test_the_tracker_turns_scans_into_keyframes_sequential_edges_and_a_pose_for_every_scan(office_log):
    from rsm_graph.io.scans import read_scans

    cfg = load_config(overrides={"loop_closure": {"enabled": False}})
    tracker = Tracker(cfg)
    scans = list(read_scans(office_log))
    made = [k for k in (tracker.add_scan(s) for s in scans) if k is not None]
    # keyframes are numbered in order, from the first usable scan on
    assert made == list(range(len(tracker.keyframes))) and len(made) > 20
    assert len(tracker.scans) == len(scans) == len(tracker.scans.stamps)
    assert [kf.scan_index for kf in tracker.keyframes] == sorted({kf.scan_index for kf in tracker.keyframes})
    # each keyframe interval has its odometry edge (the simulated log has odometry) and, here, a kept match
    g = tracker.graph
    assert g.count("odometry") == len(made) - 1 and g.count("match") == len(made) - 1 and g.count("loop") == 0
    assert all(e.j == e.i + 1 for e in g.edges)
    # with the front-end estimate as "optimum", a keyframe scan sits exactly on its keyframe
    poses = tracker.scan_poses(np.array(tracker.poses))
    assert poses.shape == (len(scans), 3) and np.all(np.isfinite(poses))
    for k, kf in enumerate(tracker.keyframes[1:], start=1):
        np.testing.assert_allclose(poses[kf.scan_index], tracker.poses[k], atol=1e-12)


def test_moving_the_keyframes_moves_the_scans_attached_to_them(office_log):
    from rsm_graph.io.scans import read_scans

    tracker = Tracker(load_config(overrides={"loop_closure": {"enabled": False}}))
    for s in itertools.islice(read_scans(office_log), 80):
        tracker.add_scan(s)
    before = tracker.scan_poses(np.array(tracker.poses))
    shift = np.array([1.0, -2.0, 0.3])
    moved = np.array([se2.compose(shift, p) for p in tracker.poses])
    tracker.set_poses(moved)
    after = tracker.scan_poses(np.array(tracker.poses))
    # a rigid move of every keyframe moves every matched scan rigidly with it
    attached = [n for n, rel in enumerate(tracker.scans.relative) if rel is not None]
    assert len(attached) > 40
    np.testing.assert_allclose(after[attached], se2.compose(shift, before[attached]), atol=1e-9)


def test_odometry_interpolation_hits_both_keyframes_and_is_odometry_when_consistent():
    odom_a, odom_b = np.array([1.0, 2.0, 0.3]), np.array([1.8, 2.4, 0.6])
    odom_s = se2.interpolate(odom_a, odom_b, 0.4)
    est_a = np.array([-3.0, 0.5, -1.0])
    est_b_consistent = se2.compose(est_a, se2.between(odom_a, odom_b))
    # odometry agrees with the optimised keyframes: the scan sits exactly where odometry puts it
    p = odometry_interpolate(est_a, est_b_consistent, odom_a, odom_b, odom_s, 0.4)
    np.testing.assert_allclose(p, se2.compose(est_a, se2.between(odom_a, odom_s)), atol=1e-12)
    est_b = se2.compose(est_b_consistent, [0.1, -0.05, 0.04])
    np.testing.assert_allclose(odometry_interpolate(est_a, est_b, odom_a, odom_b, odom_a, 0.0), est_a, atol=1e-12)
    np.testing.assert_allclose(odometry_interpolate(est_a, est_b, odom_a, odom_b, odom_b, 1.0), est_b, atol=1e-12)


def test_fuse_takes_the_weak_direction_from_odometry_and_ignores_gross_odometry_errors():
    from rsm_graph.tracking.motion import fuse

    match = np.array([0.30, 0.00, 0.00])
    corridor = np.diag([1.0, 1e-6, 1e-8])  # the match cannot see x (along the corridor)
    odom = np.array([0.36, 0.02, 0.01])
    ocov = np.diag([0.03 ** 2, 0.03 ** 2, 0.02 ** 2])
    f = fuse(match, corridor, odom, ocov)
    assert f[0] == pytest.approx(0.36, abs=1e-3)  # x from odometry
    assert abs(f[1]) < 1e-3 and abs(f[2]) < 1e-4  # y, θ from the match
    confident = fuse(match, np.diag([1e-6, 1e-6, 1e-8]), odom, ocov)
    np.testing.assert_allclose(confident, match, atol=2e-3)
    # odometry that jumped (frozen encoders catching up) is far outside the gate: the match stands
    np.testing.assert_array_equal(fuse(match, corridor, [0.3, 0.0, 1.4], ocov), match)
