"""The span gate's odometry noise (rsm_graph.tracking.motion.MotionPrior.span_prediction): the covariance of
the odometry over the scans it has been followed since the last keyframe, as the step gates' model implies."""
from __future__ import annotations

import numpy as np

from rsm_graph import se2
from rsm_graph.backend import odometry
from rsm_graph.pipeline import load_config
from rsm_graph.tracking.decision import Candidate, MotionPriorConfig, choose, gate, innovation_chi2
from rsm_graph.tracking.motion import MotionPrior

CFG = load_config(overrides={})
TIGHT = np.diag([1e-6, 1e-6, 1e-7])  # a confident match's covariance
KF = [np.zeros(3)]                   # one keyframe at the origin: kf_T_scan is the world pose


def _noisy(increments, rng):
    """The true poses of a robot whose odometry reads ``increments``, each wrong by the odometry noise model
    of that increment (x_true = x_odom ∘ Exp(ξ), ξ ~ N(0, Σ(increment)))."""
    pose, out = np.zeros(3), []
    for inc in increments:
        xi = rng.multivariate_normal(np.zeros(3), odometry.covariance(inc, CFG.odometry))
        pose = se2.compose(pose, se2.compose(inc, se2.exp(xi)))
        out.append(pose)
    return out


def _follow(m, readings, t0=0.0):
    """Ask the span prediction at every reading and remember the scan there (placed at its odometry)."""
    preds = []
    for k, o in enumerate(readings):
        preds.append(m.span_prediction(o, KF, CFG))
        m.remember(t0 + 0.1 * (k + 1), 0, o, o)
        m.prev_odom = o
    return preds


def test_the_span_covariance_is_the_sampled_covariance_of_its_noisy_increments():
    rng = np.random.default_rng(3)
    inc = np.array([0.015, 0.0, np.radians(3.0)])  # 12 small steps of a gentle turn: the floor dominates
    readings = [se2.compose(np.zeros(3), se2.exp(k * se2.log(inc))) for k in range(1, 13)]
    m = MotionPrior()
    m.restart_span(0, np.zeros(3), np.zeros(3))
    pred, cov = _follow(m, readings)[-1]
    assert np.allclose(pred, readings[-1], atol=1e-9)
    noisy = np.zeros((3000, 3))  # 3000 sampled robots, all twelve increments at once
    for _ in range(12):
        xi = rng.multivariate_normal(np.zeros(3), odometry.covariance(inc, CFG.odometry), size=len(noisy))
        noisy = se2.compose(noisy, se2.compose(np.tile(inc, (len(noisy), 1)), se2.exp(xi)))
    errors = se2.log(se2.between(np.tile(readings[-1], (len(noisy), 1)), noisy))
    sampled = np.cov(errors.T)
    np.testing.assert_allclose(np.diag(cov), np.diag(sampled), rtol=0.12)
    # twelve increments' floors, not one: a single increment of the whole span is far tighter in position
    single = odometry.covariance(readings[-1], CFG.odometry)
    assert cov[0, 0] > 3 * single[0, 0] and cov[1, 1] > 3 * single[1, 1]


def test_right_matches_on_odometry_true_to_its_model_pass_the_span_gate_at_its_probability():
    # odometry whose every increment errs as its model says, the scans matched right: the span gate may
    # reject them no more often than its χ² probability allows (0.1 %, here ≤ 1 % of 1200 spans' scans)
    rng = np.random.default_rng(5)
    on = MotionPriorConfig(span_gate=True)
    rejected = total = 0
    for _ in range(100):
        inc = np.array([rng.uniform(0.0, 0.05), 0.0, np.radians(rng.uniform(-4, 4))])
        readings = [se2.compose(np.zeros(3), se2.exp(k * se2.log(inc))) for k in range(1, 13)]
        truth = _noisy([inc] * 12, rng)
        m = MotionPrior()
        m.restart_span(0, np.zeros(3), np.zeros(3))
        prev = np.zeros(3)
        for k, (o, x) in enumerate(zip(readings, truth)):
            span = m.span_prediction(o, KF, CFG)
            step = se2.between(readings[k - 1] if k else np.zeros(3), o)
            prior = se2.compose(prev, step)
            choice = choose([Candidate(x, TIGHT, 0.95)], prior, odometry.covariance(step, CFG.odometry), on,
                            span=span)
            rejected += choice.index is None
            total += 1
            prev = x if choice.index is not None else prior
            m.remember(0.1 * (k + 1), 0, prev, o)
            m.prev_odom = o
    assert total == 1200 and rejected <= 12, rejected


def test_scans_held_still_by_a_group_ahead_fail_the_span_before_the_next_keyframe():
    # sound odometry 0.05 m per scan down a corridor; a group walking ahead holds the match still (each
    # step's 0.05 m shortfall within its gate): within the keyframe distance the span's gate stops it,
    # and the odometry is followed
    on = MotionPriorConfig(span_gate=True)
    step = np.array([0.05, 0.0, 0.0])
    m = MotionPrior()
    m.restart_span(0, np.zeros(3), np.zeros(3))
    prev, odom, taken = np.zeros(3), np.zeros(3), []
    for k in range(1, 7):                                   # 0.3 m: the default keyframe distance
        odom = se2.compose(odom, step)
        span = m.span_prediction(odom, KF, CFG)
        prior, cov = se2.compose(prev, step), odometry.covariance(step, CFG.odometry)
        held = Candidate(prev, TIGHT, 0.95)
        assert innovation_chi2(held.pose, held.covariance, prior, cov) <= gate(on.gate_probability)
        choice = choose([held], prior, cov, on, span=span)
        taken.append(choice.index is not None)
        assert choice.index is not None or choice.reason == "prior"
        prev = held.pose if choice.index is not None else prior
        m.remember(0.1 * k, 0, prev, odom)
        m.prev_odom = odom
    # taken while the shortfall is within the span's noise, then stopped for good (a rejected match leaves
    # the scan at its odometry step; the keyframe, where the span ends, is placed by the odometry)
    assert taken[0] and not taken[-1] and taken == sorted(taken, reverse=True), taken
    # without the span gate every held match is taken: the chain stays at the start, 0.3 m behind
    assert choose([Candidate(np.zeros(3), TIGHT, 0.95)], np.array([0.05, 0.0, 0.0]), cov,
                  span=(odom, span[1])).index == 0


def test_a_span_restarted_at_a_frozen_reading_starts_where_that_reading_began():
    # the odometry freezes at 0.1 m while the robot drives on; the scans place it at 0.2 and 0.3 m and the
    # span restarts there (the reading is no prior); the catch-up reading 0.4 m is predicted from 0.1 m,
    # where the frozen reading began, not 0.3 m further ahead from the scan that restarted the span
    m = MotionPrior()
    step = np.array([0.1, 0.0, 0.0])
    m.remember(0.0, 0, np.zeros(3), np.zeros(3))
    m.prev_odom = np.zeros(3)
    m.remember(0.1, 0, step, step)
    m.prev_odom = step
    for k in (2, 3):
        m.remember(0.1 * k, 0, k * step, step)   # frozen: the same reading, the scans place the robot
        m.prev_odom = step
        m.restart_span(0, k * step, step)
    pred, cov = m.span_prediction(4 * step, KF, CFG)
    assert np.allclose(pred, 4 * step, atol=1e-9)


def test_a_match_continuing_one_the_span_gate_refused_cannot_overrule_the_odometry():
    # the last scan's best match fitted its step but not the span (a group ahead holds the scans still) and
    # was refused; this scan's match fits that refused one moved by this step's odometry: its departure
    # from the odometry is the one already refused, no glitch of this step, so it cannot overrule
    on = MotionPriorConfig(span_gate=True)
    cov = odometry.covariance(np.array([0.05, 0.0, 0.0]), CFG.odometry)
    prior = np.array([0.30, 0.0, 0.0])              # the odometry's placement of this scan
    span = (prior, 4 * cov)
    held = Candidate(np.array([0.05, 0.0, 0.0]), TIGHT, 0.95)  # held 0.25 m behind: fails step and span
    assert choose([held], prior, cov, on, span=span).reason == "overruled"  # strong and clear
    refused = np.array([0.05, 0.0, 0.0])             # the refused match, moved by this step's odometry
    choice = choose([held], prior, cov, on, span=span, refused=refused)
    assert choice.index is None and choice.reason == "prior"
    # an odometry glitch still is overruled: the match agrees neither with the odometry nor the refused one
    turned = Candidate(np.array([0.30, 0.0, np.radians(40)]), TIGHT, 0.95)
    assert choose([turned], prior, cov, on, span=(prior, 4 * cov), refused=refused).reason == "overruled"
