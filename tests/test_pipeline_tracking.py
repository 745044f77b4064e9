"""The tracker's choice among initial guesses."""
from __future__ import annotations

from types import SimpleNamespace

import gtsam
import numpy as np
import pytest

from rsm_graph.pipeline import _Tracker, load_config


def _fake_match(theta: float, inlier_ratio: float):
    return SimpleNamespace(pose=gtsam.Pose2(0.0, 0.0, theta), covariance=np.eye(3) * 1e-4,
                           inlier_ratio=inlier_ratio, degenerate=False, weak_direction=None, converged=True)


def _tracker_with(outcomes):
    """A tracker whose matcher returns ``outcomes[k]`` for the k-th guess it is started from."""
    tracker = _Tracker(load_config())
    calls = []

    def match(pts, target, guess, config=None, initial_search=None):
        calls.append(np.asarray(guess, dtype=float))
        return outcomes[len(calls) - 1]

    tracker._match = match
    return tracker, calls


def test_a_far_second_guess_is_matched_even_after_a_good_match_and_the_better_one_wins():
    # wheel odometry jumped: its guess (first) lands on a wrong alignment 90° off with a passable inlier
    # ratio; the constant-velocity guess (second) is 1.5 rad away and finds the right one
    tracker, calls = _tracker_with([_fake_match(np.pi / 2, 0.55), _fake_match(0.02, 0.8)])
    match, decision = tracker._match_best(np.zeros((30, 2)), [np.array([0.0, 0.0, 1.5]), np.zeros(3)])
    assert len(calls) == 2
    assert decision.action == "keep" and match.pose.theta() == pytest.approx(0.02)


def test_the_first_match_is_kept_when_it_is_better_than_the_far_guess():
    tracker, calls = _tracker_with([_fake_match(0.01, 0.8), _fake_match(1.2, 0.6)])
    match, _ = tracker._match_best(np.zeros((30, 2)), [np.zeros(3), np.array([0.0, 0.0, 1.2])])
    assert len(calls) == 2
    assert match.pose.theta() == pytest.approx(0.01)


def test_a_guess_the_good_match_already_covers_is_not_matched_again():
    # auto_max_correction is (0.3 m, 0.1 rad): a second guess 0.04 rad from the match ends in the same place
    tracker, calls = _tracker_with([_fake_match(0.01, 0.8), _fake_match(0.0, 0.9)])
    match, _ = tracker._match_best(np.zeros((30, 2)), [np.zeros(3), np.array([0.1, 0.0, 0.05])])
    assert len(calls) == 1
    assert match.inlier_ratio == 0.8


def test_after_a_weak_first_match_the_second_guess_is_matched():
    tracker, calls = _tracker_with([_fake_match(0.0, 0.3), _fake_match(0.01, 0.7)])
    match, decision = tracker._match_best(np.zeros((30, 2)), [np.zeros(3), np.array([0.01, 0.0, 0.0])])
    assert len(calls) == 2 and decision.action == "keep" and match.inlier_ratio == 0.7
