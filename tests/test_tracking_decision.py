"""Decisions that weigh the scans' evidence and the motion prior (rsm_graph.tracking.decision.py), the report of
jumps nothing supports (rsm_graph/backend/chain_check.py), and the simulated odometry drift model."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.backend.chain_check import unsupported_jumps
from rsm_graph.graph import PoseGraph
from rsm_graph.jumps import jumps
from rsm_graph.tracking.decision import Candidate, MotionPriorConfig, choose, gate, innovation_chi2

TIGHT = np.diag([1e-4, 1e-4, 1e-5])
ODOM_COV = np.diag([0.04 ** 2, 0.04 ** 2, np.radians(1.0) ** 2])  # a 0.2 m step under the default model
PRIOR = np.array([0.2, 0.0, 0.0])  # odometry: 0.2 m straight ahead


def test_innovation_chi2_is_the_mahalanobis_norm_of_the_difference():
    assert innovation_chi2(PRIOR, TIGHT, PRIOR, ODOM_COV) == pytest.approx(0.0)
    off = se2.compose(PRIOR, np.array([0.0, 0.1, 0.0]))
    assert innovation_chi2(off, TIGHT, PRIOR, ODOM_COV) == pytest.approx(0.1 ** 2 / (1e-4 + 0.04 ** 2))
    assert gate(0.999) == pytest.approx(16.27, abs=0.01)


def test_a_match_far_from_sound_odometry_with_a_passable_ratio_yields_the_odometry():
    # the hospital corridor: odometry 0.2 m ahead, the best inlier ratio 1.9 m and 49° away
    passable = MotionPriorConfig().override_inlier_ratio - 0.05
    wrong = Candidate(np.array([1.9, 0.4, np.radians(49)]), TIGHT, passable)
    choice = choose([wrong], PRIOR, ODOM_COV)
    assert choice.index is None and choice.reason == "prior"
    # without the prior (no odometry) the same candidate would be taken: the rule, not the matcher, decides
    assert choose([wrong]).index == 0


def test_a_consistent_candidate_beats_a_better_ratio_that_contradicts_the_odometry():
    # fhw at 296.9 s: the wrong alignment has the higher ratio, but not by a clear margin over a strong bar
    right = Candidate(np.array([0.21, 0.01, 0.005]), TIGHT, 0.62)
    wrong = Candidate(np.array([0.2, 0.0, np.radians(91)]), TIGHT, 0.65)
    choice = choose([right, wrong], PRIOR, ODOM_COV)
    assert choice.index == 0 and choice.reason == "consistent"


def test_two_far_optima_nearly_as_good_are_ambiguous_and_the_odometry_stands():
    a = Candidate(np.array([1.5, 0.0, np.radians(70)]), TIGHT, 0.9)
    b = Candidate(np.array([0.0, 1.2, np.radians(-40)]), TIGHT, 0.88)
    assert choose([a, b], PRIOR, ODOM_COV).index is None
    assert choose([a], PRIOR, ODOM_COV).index == 0  # alone, the same evidence is clear


def test_an_odometry_glitch_is_overruled_by_clear_scans():
    # mit-csail at 337.8 s: odometry jumped 70°; the scans agree strongly on straight ahead
    glitch = np.array([0.2, 0.0, np.radians(70)])
    right = Candidate(np.array([0.2, 0.0, 0.0]), TIGHT, 0.9)
    wrong = Candidate(np.array([0.2, 0.0, np.radians(90)]), TIGHT, 0.55)  # from the glitched guess
    choice = choose([wrong, right], glitch, ODOM_COV)
    assert choice.index == 1 and choice.reason == "overruled"


def test_a_degenerate_match_sliding_along_its_weak_direction_stays_consistent():
    # a corridor match inflated along x (the edge policy's degenerate covariance) 0.5 m off the odometry
    cov = TIGHT + np.diag([1.0, 0.0, 0.0])
    slid = Candidate(np.array([0.7, 0.0, 0.0]), cov, 0.8)
    assert choose([slid], PRIOR, ODOM_COV).reason == "consistent"


def test_disabled_prior_and_no_kept_candidate():
    wrong = Candidate(np.array([1.9, 0.4, 0.8]), TIGHT, 0.7)
    assert choose([wrong], PRIOR, ODOM_COV, MotionPriorConfig(enabled=False)).index == 0
    assert choose([Candidate(PRIOR, None, 0.2)], PRIOR, ODOM_COV).index is None


# ---- the chain that cannot tear silently ----------------------------------------------------------

def _chain(n=6, step=np.array([1.0, 0.0, 0.0])):
    g = PoseGraph()
    poses = [np.zeros(3)]
    for k in range(1, n):
        poses.append(se2.compose(poses[-1], step))
    for k, p in enumerate(poses):
        g.add_node(k, p)
    for k in range(1, n):
        g.add_edge(k - 1, k, step, TIGHT, "match")
        g.add_edge(k - 1, k, step, ODOM_COV, "odometry")
    return g, np.array(poses)


def test_a_step_neither_odometry_nor_match_supports_is_reported_with_its_size():
    g, poses = _chain()
    torn = poses.copy()
    torn[3:] = se2.compose(np.array([0.0, 1.5, 0.0]), torn[3:])  # the optimum tore interval 2→3 by 1.5 m
    found = unsupported_jumps(g, range(len(poses)), torn, gate(0.999))
    assert [(u.i, u.j) for u in found] == [(2, 3)]
    assert found[0].translation_m == pytest.approx(1.5, abs=1e-6)
    assert unsupported_jumps(g, range(len(poses)), poses, gate(0.999)) == []


def test_a_step_a_match_supports_against_the_odometry_is_not_reported():
    g, poses = _chain()
    glitch = se2.compose(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.2]))
    g.edges = [e if not (e.kind == "odometry" and e.i == 2) else type(e)(e.i, e.j, glitch, covariance=e.covariance, kind=e.kind)
               for e in g.edges]
    assert unsupported_jumps(g, range(len(poses)), poses, gate(0.999)) == []
    # the same interval without the match edge: nothing supports the optimum's step
    g.edges = [e for e in g.edges if not (e.kind == "match" and e.i == 2)]
    assert [(u.i, u.j) for u in unsupported_jumps(g, range(len(poses)), poses, gate(0.999))] == [(2, 3)]


# ---- jump detection and the drift model -----------------------------------------------------------

def test_jumps_finds_one_event_per_disagreeing_stretch():
    stamps = np.arange(50) * 0.5
    ref = np.c_[stamps * 0.4, np.zeros(50), np.zeros(50)]
    est = ref.copy()
    est[20:, 2] += np.radians(30)   # a 30° step at scan 20 (poses rotated in place)
    found = jumps(ref, est, stamps)
    assert len(found) == 1 and found[0].rotation_deg == pytest.approx(30, abs=1e-6)
    assert jumps(ref, ref, stamps) == []
    assert len(jumps(ref, est, None)) == 1  # clockless: one-step windows


def test_drift_model_is_seeded_drifts_and_keeps_the_reference_untouched():
    from rsm_graph.sim.odometry_drift import DriftModel, drift_odometry

    n = 400
    ref = np.c_[np.arange(n) * 0.5, np.sin(np.arange(n) / 20.0), np.zeros(n)]
    ref.flags.writeable = False
    a, b = drift_odometry(ref, seed=3), drift_odometry(ref, seed=3)
    assert np.array_equal(a.poses, b.poses) and a.events == b.events
    assert not np.array_equal(a.poses, drift_odometry(ref, seed=4).poses)
    assert np.allclose(a.poses[0], ref[0]) and np.linalg.norm(a.poses[-1, :2] - ref[-1, :2]) > 0.5
    quiet = DriftModel(scale_sigma=0, turn_bias_sigma=0, heading_bias_sigma=0, xy_walk=0, heading_walk_per_m=0,
                       heading_walk_per_rad=0, slips_per_100m=0, jumps_per_100m=0, dropouts_per_100m=0)
    assert np.allclose(drift_odometry(ref, quiet, seed=0).poses, ref)
    kinds = {e[1] for e in drift_odometry(ref, DriftModel(jumps_per_100m=20, dropouts_per_100m=20), 0).events}
    assert {"dropout"} <= kinds and kinds & {"heading jump", "translation jump"}


# ---- the tracker on a simulated log ---------------------------------------------------------------

def _office(duration=8.0):
    from rsm_graph.sim.lidar import laser_pose
    from rsm_graph.sim.simulate import SimConfig, generate, to_scans
    from rsm_graph.sim.world import load_world

    log = generate(load_world("office"), SimConfig(duration=duration, movers=False), seed=1)
    return log, to_scans(log), log.laser_truth(), laser_pose(log.odom, log.lidar)


@pytest.mark.parametrize("clock, glitch_deg", [(True, 60), (False, 60), (False, 120)])
def test_pipeline_follows_clear_scans_through_an_odometry_glitch(clock, glitch_deg):
    # with a clock the glitched step contradicts the constant-velocity prediction and is no prior; without
    # one (stamps all equal) the scans must overrule it on their own evidence. A glitch of 120° is beyond
    # the matcher's search window (0.6 rad) around the odometry's guess: every match from it fails, and
    # the robot's last motion repeated is the hypothesis that finds the scan
    import dataclasses

    from rsm_graph.io.scan import with_odom
    from rsm_graph.pipeline import load_config, run_scans

    log, scans, truth, odom = _office()
    inc = se2.between(odom[:-1], odom[1:])
    inc[39, 2] += np.radians(glitch_deg)  # the wheel odometry turns too far in one step at scan 40
    glitched = [odom[0]]
    for d in inc:
        glitched.append(se2.compose(glitched[-1], d))
    off = se2.from_pose2(scans[0].laser_offset)
    fed = [with_odom(s if clock else dataclasses.replace(s, stamp=0.0), se2.compose(p, se2.inverse(off)))
           for s, p in zip(scans, glitched)]
    assert len(jumps(truth, np.array(glitched), log.stamps)) == 1  # the odometry has the jump
    res = run_scans(fed, load_config(overrides={"loop_closure": {"enabled": False}}))
    assert jumps(truth, res.poses, log.stamps) == []              # the estimate does not
    assert res.report.motion_prior.get("no prior" if clock else "overruled", 0) >= 1
    assert res.report.unsupported_jumps == ()


def _long_corridor(duration=10.0):
    # plain walls 2.4 m apart, both ends beyond the 8 m range: nothing in a scan tells where along the
    # corridor the robot is, only its distance to the walls and its heading
    import dataclasses

    from rsm_graph.sim.lidar import LidarConfig, laser_pose
    from rsm_graph.sim.motion import OdometryConfig
    from rsm_graph.sim.simulate import SimConfig, generate, to_scans
    from rsm_graph.sim.world import world_from_dict

    world = world_from_dict({"name": "long corridor", "segments": [[0, 0, 200, 0], [200, 0, 200, 2.4],
                                                                   [200, 2.4, 0, 2.4], [0, 2.4, 0, 0]],
                             "route": [[90, 1.2], [150, 1.2]]})
    cfg = SimConfig(duration=duration, movers=False, lidar=LidarConfig(range_max=8.0),
                    odometry=dataclasses.replace(OdometryConfig(), slip_per_min=0.0))
    log = generate(world, cfg, seed=2)
    return log, to_scans(log), log.laser_truth(), laser_pose(log.odom, log.lidar)


def test_pipeline_follows_sound_odometry_where_the_scans_are_ambiguous():
    # the scan matcher alone cannot measure motion along a plain corridor; with sound wheel odometry the
    # estimate must follow the odometry there, with no jump and no larger error than the odometry's own
    import dataclasses

    from rsm_graph.metrics import ate
    from rsm_graph.pipeline import load_config, run_scans

    log, scans, truth, odom = _long_corridor()
    cfg = load_config(overrides={"loop_closure": {"enabled": False}})
    travelled = float(np.hypot(*(truth[-1, :2] - truth[0, :2])))
    assert travelled > 5.0
    blind = run_scans([dataclasses.replace(s, odom=None) for s in scans], cfg)  # the scans alone
    along = lambda p: float(se2.between(p[0], p[-1])[0])  # noqa: E731 - progress along the corridor
    assert abs(along(blind.poses) - along(truth)) > 0.25 * travelled  # the premise: the scans are ambiguous
    res = run_scans(scans, cfg)
    assert jumps(truth, res.poses, log.stamps) == []
    assert abs(along(res.poses) - along(truth)) <= abs(along(odom) - along(truth)) + 0.05
    assert ate(res.poses, truth).rmse <= ate(odom, truth).rmse + 0.05
    assert res.report.unsupported_jumps == ()


def test_a_strong_consistent_optimum_is_taken_over_a_stronger_one_that_contradicts_the_odometry():
    # belgioioso scan 102: 0.95 at 13° from a sound odometry step, 0.73 where the odometry says
    bar = MotionPriorConfig().override_inlier_ratio
    right = Candidate(np.array([0.2, 0.0, 0.01]), TIGHT, bar + 0.1)
    wrong = Candidate(np.array([0.2, 0.0, np.radians(14)]), TIGHT, 0.95)
    assert choose([wrong, right], PRIOR, ODOM_COV).index == 1
    # a weak consistent optimum is no such evidence: clear scans still overrule the odometry
    weak = Candidate(right.pose, TIGHT, bar - 0.2)
    assert choose([wrong, weak], PRIOR, ODOM_COV).reason == "overruled"


def test_a_frozen_odometry_reading_is_no_prior_and_its_catch_up_is_taken_from_where_it_froze():
    from rsm_graph.pipeline import load_config
    from rsm_graph.tracking.motion import MotionPrior

    cfg = load_config(overrides={})
    m = MotionPrior()
    kf = [np.zeros(3)]
    step = np.array([0.5, 0.0, 0.0])
    odo = [np.zeros(3), step, 2 * step]          # moving 0.5 m per scan, stamps 2 s apart (no CV guess)
    for k, o in enumerate(odo):
        m.remember(2.0 * k, 0, k * step, o)
        m.prev_odom = o
    frozen = odo[-1].copy()                       # the odometry repeats its reading while the robot moves
    g = m.guesses(6.0, frozen, frozen, kf)
    assert any(np.allclose(x, 3 * step, atol=1e-6) for x in g)  # the constant-velocity guess is matched
    assert m.odometry_prediction(6.0, frozen, frozen, g, kf, cfg) == (None, None)
    m.remember(6.0, 0, 3 * step, frozen)          # the scans placed it right
    m.prev_odom = frozen
    caught_up = 4 * step                          # then the odometry catches up in one step
    g = m.guesses(8.0, caught_up, caught_up, kf)
    prior, _ = m.odometry_prediction(8.0, caught_up, caught_up, g, kf, cfg)
    assert np.allclose(prior, 4 * step, atol=1e-6)  # from where it froze, not 1 m ahead of the scans


def test_odometry_the_constant_velocity_check_doubts_is_kept_only_where_a_strong_match_backs_it():
    # fhw scan 59: the robot reverses its turn; odometry and a 0.66 match agree, the constant velocity not
    from rsm_graph.tracking.decision import corroborated

    bar = MotionPriorConfig().override_inlier_ratio
    turn = np.array([0.1, 0.15, 1.4])
    backed = Candidate(np.array([0.1, 0.15, 1.38]), TIGHT, bar + 0.05)
    elsewhere = Candidate(np.array([0.0, 0.07, -0.39]), TIGHT, 0.83)
    assert corroborated([elsewhere, backed], turn, ODOM_COV)
    assert not corroborated([elsewhere], turn, ODOM_COV)                     # a glitch: nothing strong there
    assert not corroborated([elsewhere, Candidate(backed.pose, TIGHT, bar - 0.2)], turn, ODOM_COV)


def test_the_span_gate_stops_a_match_creeping_short_of_the_odometry():
    # a group walking ahead down a corridor holds the scans still: 0.1 m behind this 0.2 m step (within its
    # gate), 0.6 m behind the 0.8 m the odometry drove since the keyframe (far outside that span's noise)
    creep = Candidate(np.array([0.1, 0.0, 0.0]), TIGHT, 0.95)
    span = (np.array([0.7, 0.0, 0.0]), np.diag([0.1 ** 2, 0.1 ** 2, np.radians(2.0) ** 2]))
    assert choose([creep], PRIOR, ODOM_COV, span=span).index == 0  # the key is off by default
    on = MotionPriorConfig(span_gate=True)
    choice = choose([creep], PRIOR, ODOM_COV, on, span=span)
    assert choice.index is None and choice.reason == "prior"  # it fits the step: no glitch, no overruling
    # a match that keeps up with the odometry over the span passes both gates
    assert choose([Candidate(np.array([0.7, 0.0, 0.0]), TIGHT, 0.9)], np.array([0.7, 0.0, 0.0]), ODOM_COV, on,
                  span=span).reason == "consistent"


def test_odometry_seconded_by_constant_velocity_is_not_overruled_when_asked():
    wrong = Candidate(np.array([0.2, 0.0, np.radians(30)]), TIGHT, 0.95)
    assert choose([wrong], PRIOR, ODOM_COV, seconded=True).reason == "overruled"  # off by default
    choice = choose([wrong], PRIOR, ODOM_COV, MotionPriorConfig(seconded=True), seconded=True)
    assert choice.index is None and choice.reason == "prior"
