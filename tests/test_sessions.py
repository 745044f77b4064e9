"""Many logs, one run: split logs continue each other; separate sessions are kept apart (rsm_graph/sessions.py)."""
import dataclasses
import gzip
import json

import numpy as np
import pytest

from rsm_graph import cli, se2
from rsm_graph.config import PipelineConfig
from rsm_graph.io.scans import read_scans
from rsm_graph.io.tum import read_tum
from rsm_graph.sessions import LogSpan, continuation


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    d = tmp_path_factory.mktemp("sessions")
    assert cli.main(["simulate", "corridor", "--seed", "3", "--duration", "20", "--out", str(d), "--name", "c"]) == 0
    return d / "c.clf.gz"


def _split(log, a, b, fraction=0.5):
    with gzip.open(log, "rt") as fh:
        lines = fh.readlines()
    laser = [k for k, ln in enumerate(lines) if ln.startswith("ROBOTLASER1")]
    cut = laser[int(len(laser) * fraction)]
    a.write_text("".join(lines[:cut]))
    b.write_text("".join(lines[cut:]))


def test_a_log_split_in_two_files_gives_the_trajectory_of_the_whole(log, tmp_path, capsys):
    a, b = tmp_path / "a.clf", tmp_path / "b.clf"
    _split(log, a, b)
    assert cli.main(["run", str(log), "--out", str(tmp_path / "whole"), "--no-progress"]) == 0
    # given in the wrong order: the logs are ordered by their stamps
    assert cli.main(["run", str(b), str(a), "--out", str(tmp_path / "split"), "--no-progress"]) == 0
    assert "b.clf continues" in capsys.readouterr().out
    tw, pw = read_tum(tmp_path / "whole" / "trajectory.tum")
    ts, ps = read_tum(tmp_path / "split" / "trajectory.tum")
    assert np.array_equal(tw, ts)
    d = se2.between(pw, ps)
    assert np.hypot(d[:, 0], d[:, 1]).max() < 1e-9 and np.abs(d[:, 2]).max() < 1e-9
    report = json.loads((tmp_path / "split" / "report.json").read_text())
    assert report["logs"] == [str(a), str(b)]
    # export reads both logs again
    assert cli.main(["export", str(tmp_path / "split"), str(tmp_path / "t.csv"), "--to", "csv"]) == 0


def _span(scans, path="x"):
    stamps = np.array([s.stamp for s in scans])
    return LogSpan(path, tuple(scans), float(np.diff(stamps).max()))


def test_continuation_needs_continuous_time_and_odometry(log):
    scans = list(read_scans(log))
    cfg = PipelineConfig()
    a, b = _span(scans[:100], "a"), _span(scans[100:], "b")
    assert continuation(a, b, cfg).continues
    # a pause longer than any inside the logs: a separate session
    late = [dataclasses.replace(s, stamp=s.stamp + 60.0) for s in scans[100:]]
    c = continuation(a, _span(late), cfg)
    assert not c.continues and "pause" in c.reason
    # odometry restarted at zero (switched off and on): a separate session, even right after
    first = scans[100].odom
    reset = [dataclasses.replace(s, odom=se2.compose(se2.inverse(first), s.odom)) for s in scans[100:]]
    c = continuation(a, _span(reset), cfg)
    assert not c.continues and "odometry" in c.reason and c.odometry_chi2 > 100
    # overlapping in time: not a continuation
    assert not continuation(a, _span(scans[50:]), cfg).continues


def _restarted(log):
    """The sim log with its odometry restarted at zero (a robot switched off and on)."""
    return dataclasses.replace(log, odom=se2.compose(se2.inverse(log.odom[0]), log.odom))


@pytest.mark.slow
def test_separate_sessions_are_linked_without_a_guess_and_an_unrelated_one_is_reported(tmp_path, capsys):
    from rsm_graph.metrics import ate
    from rsm_graph.sim.simulate import SimConfig, generate, write_log
    from rsm_graph.sim.world import load_world

    w = load_world("warehouse")
    # the second session starts 15 m from the first one's start, drives the other way, 16 minutes later,
    # with its own odometry frame: only the scans relate the two
    s1 = generate(w, SimConfig(duration=14.0, movers=False), 1, route=[[3, 2.2], [37, 2.2]])
    s2 = _restarted(generate(w, SimConfig(duration=10.0, movers=False, start_stamp=2000.0), 2,
                             route=[[18, 2.2], [3, 2.2]]))
    s3 = _restarted(generate(load_world("office"), SimConfig(duration=8.0, movers=False, start_stamp=3000.0), 3))
    logs = [write_log(log, tmp_path, name)["log"] for name, log in (("s1", s1), ("s2", s2), ("s3", s3))]
    out = tmp_path / "out"
    assert cli.main(["run", *map(str, logs), "--out", str(out), "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "session 2" in captured.out and "session(s) 3 could not be linked" in captured.err
    report = json.loads((out / "report.json").read_text())
    assert [s["linked"] for s in report["sessions"]] == [True, True, False]
    assert report["unlinked"] == [3] and report["sessions"][1]["linked_to"] == 1
    assert len(report["sessions"][1]["link"]["matches"]) >= 2 and report["joint_graph"]["place_edges"] >= 2
    for name in ("map.pgm", "map.yaml", "trajectory.png", "graph.g2o"):
        assert (out / name).is_file()
    # one rigid alignment for both linked sessions: the second lies where it was, in the first one's frame
    est, ref = [], []
    for k, log in ((1, s1), (2, s2)):
        t, p = read_tum(out / f"session_{k}" / "trajectory.tum")
        assert np.array_equal(t, log.stamps)
        est.append(p)
        ref.append(log.laser_truth())
    joint = ate(np.vstack(est), np.vstack(ref))
    alone = ate(est[0], ref[0])
    assert joint.rmse < 1.5 * alone.rmse, (joint.rmse, alone.rmse)
    # the unlinked session keeps its own (odometry) frame: its first pose is its restarted odometry's
    t3, p3 = read_tum(out / "session_3" / "trajectory.tum")
    assert np.allclose(p3[0], read_scans(logs[2]).__next__().laser_odom(), atol=1e-9)
    # export: a session folder is an ordinary run folder; the many-session folder says so
    assert cli.main(["export", str(out), str(tmp_path / "x.csv"), "--to", "csv"]) != 0
    assert "export one of its session_K folders" in capsys.readouterr().err
    assert cli.main(["export", str(out / "session_2"), str(tmp_path / "s2.csv"), "--to", "csv"]) == 0


def test_queries_are_tried_spread_over_the_session():
    from rsm_graph.backend.place_search import spread_order

    for n in (1, 2, 7, 16, 33):
        order = spread_order(n)
        assert sorted(order) == list(range(n))
    assert spread_order(9)[:3] == [0, 8, 4]


def _keyframes(log, offset, error, every=8):
    from rsm_graph.backend.session_loops import session_keyframes
    from rsm_graph.sim.simulate import to_scans

    scans = to_scans(log)[::every]
    truth = log.laser_truth()[::every]
    return session_keyframes(offset, se2.compose(error, truth), scans, PipelineConfig()), truth


@pytest.fixture(scope="module")
def revisit():
    """Two sessions driving the same warehouse aisle (ground truth poses, the second with a link error)."""
    from rsm_graph.sim.simulate import SimConfig, generate
    from rsm_graph.sim.world import load_world

    w = load_world("warehouse")
    a = generate(w, SimConfig(duration=8.0, movers=False), 1, route=[[3, 2.2], [37, 2.2]])
    b = generate(w, SimConfig(duration=8.0, movers=False, start_stamp=2000.0), 2, route=[[4, 2.2], [37, 2.2]])
    return a, b


def test_cross_session_loops_measure_the_true_relative_pose_and_the_gate_rejects_a_wrong_link(revisit):
    from rsm_graph.backend.session_loops import cross_loops

    a, b = revisit
    cfg = PipelineConfig()
    old, ta = _keyframes(a, 0, np.zeros(3))
    # a small link error: verified loop closures measure the true j_T_i, not the (wrong) estimate
    new, tb = _keyframes(b, 100, np.array([0.06, -0.04, np.radians(0.4)]))
    found, counts = cross_loops(old, new, [(0, 0)], cfg)
    assert counts["accepted"] == len(found) >= 3, counts
    right = len(found)
    for c in found:
        assert c.j < 100 <= c.i
        true = se2.between(ta[c.j], tb[c.i - 100])
        predicted = se2.between(old.poses[c.j], new.poses[c.i - 100])
        d, p = se2.between(true, c.pose), se2.between(true, predicted)
        assert np.hypot(d[0], d[1]) < 0.5 * np.hypot(p[0], p[1]) and abs(d[2]) < 0.5 * abs(p[2])
    # a link 1.2 m off, tied at the start: near the tie, where the drift the gate allows is small, the χ²
    # gate rejects the matches; far from it, 1.2 m is within the drift of the path and they are kept
    wrong, _ = _keyframes(b, 100, np.array([1.2, 0.0, 0.0]))
    found, counts = cross_loops(old, wrong, [(0, 0)], cfg)
    assert counts["rejected"].get("gate", 0) >= 3 and len(found) < right, (counts, right)


def test_the_joint_map_of_linked_sessions_is_made_as_one_runs_map(tmp_path):
    # moving bodies labelled per session and the change rule: one linked session's joint map is its own
    from rsm_graph.io.occupancy import build_grid
    from rsm_graph.outputs import run_grid
    from rsm_graph.pipeline import run_pipeline
    from rsm_graph.sessions import Session, joint_map
    from rsm_graph.sim.simulate import SimConfig, generate, write_log
    from rsm_graph.sim.world import load_world

    log = write_log(generate(load_world("warehouse"), SimConfig(duration=6.0), 4), tmp_path, "w")["log"]
    res = run_pipeline(log, PipelineConfig(), progress=False)
    assert res.keyframe_labels is not None and any(lab.any() for lab in res.keyframe_labels)
    own, _ = run_grid(res)
    joint, _ = joint_map([Session(1, (str(log),), res, True, None, None)])
    assert joint.origin == own.origin and np.array_equal(joint.log_odds, own.log_odds)
    # not vacuous: every return and no change rule would give another map here
    plain = build_grid(res.keyframe_poses, list(res.keyframe_scans), resolution=own.resolution, frame="laser")
    assert plain.shape != own.shape or not np.array_equal(plain.log_odds, own.log_odds)
