"""Moving objects end to end: the pipeline's per-beam dynamic labels, labels.npz, and maps without ghosts.

Small simulated rooms of a few seconds: a person walking through is labelled dynamic and leaves no
trace in the map; a parked cart that never moves is static and stays in the map; a door seen closed on
the first lap and open on the second is cleared; a cart that rests through the first pass and is then
taken away is cleared by the map's change rule.
"""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from rsm_graph.config import ConfigError
from rsm_graph.frontend.config import PersistenceConfig
from rsm_graph.io.clearing import grid_options
from rsm_graph.io.labels import read_labels
from rsm_graph.io.occupancy import build_grid
from rsm_graph.pipeline import load_config, run_scans, write_outputs
from rsm_graph.sim.simulate import SimConfig, generate, to_scans
from rsm_graph.sim.world import world_from_dict
from rsm_graph.tracking.dynamics import label_scans

ROOM = [[0, 0, 10, 0], [10, 0, 10, 6], [10, 6, 0, 6], [0, 6, 0, 0]]


def _room(movers=(), boxes=(), route=((1.5, 1.5), (8.5, 1.5))):
    return world_from_dict({"name": "room", "segments": ROOM, "boxes": [list(b) for b in boxes],
                            "route": [list(p) for p in route], "movers": [dict(m) for m in movers]})


def _occupied(grid, xy) -> bool:
    r, c = grid.world_to_cell(np.asarray(xy, float))[0]
    return bool(grid.trinary()[r, c] == 1)


def _cells_near(grid, points, radius) -> int:
    """Occupied cells within ``radius`` of any of ``points``."""
    t = grid.trinary()
    rr, cc = np.nonzero(t == 1)
    xy = np.column_stack([grid.origin[0] + (cc + 0.5) * grid.resolution, grid.origin[1] + (rr + 0.5) * grid.resolution])
    d = np.min(np.hypot(xy[:, None, 0] - points[None, :, 0], xy[:, None, 1] - points[None, :, 1]), axis=1)
    return int(np.count_nonzero(d < radius))


def test_walking_person_is_dynamic_and_absent_from_the_map(tmp_path):
    # the person walks across the room (y = 4.5 → 1.5 is the robot's lane; x = 5 its path) at 1.2 m/s
    world = _room(movers=[{"kind": "person", "path": [[5, 5.5], [5, 0.5]], "speed": 1.2}])
    log = generate(world, replace(SimConfig(), duration=4.0), seed=3)
    scans = to_scans(log)
    result = run_scans(scans, load_config(None, {"keyframes": {"distance": 0.2}, "dynamics": {"labels": True}}))
    assert result.labels is not None and len(result.labels) == len(scans)
    flags = np.concatenate([d[s.valid] for d, s in zip(result.labels, scans)])
    truth = np.concatenate([m[s.valid] for m, s in zip(log.on_mover, scans)])
    assert truth.sum() > 100
    recall = (flags & truth).sum() / truth.sum()
    precision = (flags & truth).sum() / max(flags.sum(), 1)
    assert recall > 0.9 and precision > 0.8, (precision, recall)
    # the map of the run: the walls are there, the person's path is not
    out = write_outputs(result, tmp_path / "run")
    report = json.loads((out / "report.json").read_text())
    assert report["dynamic_labels"]["dynamic_beams"] == int(flags.sum())
    stamps, labels = read_labels(out / "labels.npz")
    assert np.allclose(stamps, result.stamps) and all(np.array_equal(a, b) for a, b in zip(labels, result.labels))
    # the map from the static returns (every scan, at the true poses so that it reads in world coordinates)
    gt = log.laser_truth()
    static = build_grid(gt, scans, frame="laser", hit_masks=[~d for d in result.labels])
    path = np.column_stack([np.full(50, 5.0), np.linspace(0.5, 5.5, 50)])
    assert _cells_near(static, path, 0.3) == 0
    assert _occupied(static, (5.0, 6.0 - 0.02)) and _occupied(static, (5.0, 0.02))


def test_a_dynamic_return_marks_nothing_occupied_but_its_ray_still_clears():
    from rsm_graph.io.scan import make_scan

    # two beams straight ahead: at 3 m a wall; in the next two scans a person at 1.5 m in front of it
    angles0, inc = -0.01, 0.02
    wall = make_scan(0.0, np.array([3.0, 3.0]), angles0, inc, 0.0, 10.0)
    person = make_scan(0.1, np.array([1.5, 1.5]), angles0, inc, 0.0, 10.0)
    poses = np.zeros((3, 3))
    kept = build_grid(poses, [wall, person, person], frame="laser")
    assert _occupied(kept, (1.48, 0.0)) and _occupied(kept, (2.98, 0.0))
    dyn = np.array([False, False])
    masked = build_grid(poses, [wall, person, person], frame="laser", hit_masks=[None, dyn, dyn])
    assert not _occupied(masked, (1.48, 0.0)) and _occupied(masked, (2.98, 0.0))
    assert masked.trinary()[tuple(masked.world_to_cell((1.0, 0.0))[0])] == 0   # the ray still clears
    with pytest.raises(ValueError, match="hit masks"):
        build_grid(poses, [wall, person, person], frame="laser", hit_masks=[None])


def test_parked_cart_is_static():
    # a cart parked beside the robot's lane, never moving: a box of the world, present in every scan
    world = _room(boxes=[(5.0, 3.2, 1.2, 0.8, 0.0)])
    log = generate(world, replace(SimConfig(), duration=4.0), seed=4)
    scans = to_scans(log)
    labels = label_scans(scans, log.laser_truth(), PersistenceConfig())
    flags = np.concatenate([d[s.valid] for d, s in zip(labels, scans)])
    assert flags.mean() < 0.02
    # the cart's own returns: beams ending near the box
    pts, hit = [], []
    for d, s, p in zip(labels, scans, log.laser_truth()):
        q = s.points()
        c, sn = np.cos(p[2]), np.sin(p[2])
        w = np.column_stack([p[0] + c * q[:, 0] - sn * q[:, 1], p[1] + sn * q[:, 0] + c * q[:, 1]])
        near = (np.abs(w[:, 0] - 5.0) < 0.7) & (np.abs(w[:, 1] - 3.2) < 0.5)
        hit.append(d[s.valid][near])
    cart = np.concatenate(hit)
    assert len(cart) > 200 and cart.mean() < 0.02
    # and it is in the map of the static returns: the face towards the robot's lane, cell by cell
    grid = build_grid(log.laser_truth(), scans, frame="laser", hit_masks=[~d for d in labels])
    face = np.column_stack([np.arange(4.45, 5.6, 0.05), np.full(23, 2.8)])
    assert _cells_near(grid, face, 0.06) >= 20


def test_door_open_between_laps_is_cleared():
    # a door across the room's far end (x = 9) is closed on the first pass and open on the second; the
    # robot drives towards it twice; the final map shows the doorway free, the walls occupied
    door = {"kind": "door", "hinge": [9, 2], "length": 2.0, "closed_deg": 90, "open_deg": 0,
            "period": 20.0, "phase": 0.0}
    world = _room(movers=[door], route=((1.5, 3.0), (6.5, 3.0), (1.5, 3.0), (6.5, 3.0)))
    log = generate(world, replace(SimConfig(), duration=14.0), seed=5)
    scans = to_scans(log)
    gt = log.laser_truth()
    labels = label_scans(scans, gt, PersistenceConfig())
    first = [k for k, t in enumerate(log.stamps - log.stamps[0]) if t < 5.0]
    closed_door = build_grid(gt[first], [scans[k] for k in first], frame="laser",
                             hit_masks=[~labels[k] for k in first])
    assert _occupied(closed_door, (9.0 + 0.02, 3.0))   # first lap: the door is there
    grid = build_grid(gt, scans, frame="laser", hit_masks=[~d for d in labels])
    assert not _occupied(grid, (9.0 + 0.02, 3.0))       # cleared once seen open
    assert _occupied(grid, (10.0 - 0.02, 3.0))          # the wall behind the doorway


def test_cart_that_rests_then_leaves_is_cleared():
    # a cart stands beside the lane while the robot drives down it, turns and starts back (11.5 s, every
    # scan sees it); then it is taken away (to a place outside the room) and the robot sees its place free
    # for the last 2.5 s. The map uses every third scan (keyframes 0.3 m apart at 1 m/s): 7 views of the
    # place free, too few to outweigh the rest in accumulated log-odds, enough for the change rule
    cart = {"kind": "relocated", "poses": [[5.0, 3.6, 0], [20.0, 20.0, 0]], "times": [11.5], "size": [1.2, 0.8]}
    world = _room(movers=[cart], route=((1.0, 1.5), (8.5, 1.5), (1.0, 1.5)))
    log = generate(world, replace(SimConfig(), duration=14.0), seed=7)
    scans = to_scans(log)
    gt = log.laser_truth()
    labels = label_scans(scans, gt, PersistenceConfig())
    kw = dict(frame="laser", hit_masks=[~d for d in labels], scan_step=3)
    face = [(x, 3.2 + 0.02) for x in np.arange(4.6, 5.45, 0.1)]
    kept = build_grid(gt, scans, **kw, **grid_options(load_config(None, {"dynamics": {"clear_views": 0}}), 0.05))
    assert np.mean([_occupied(kept, p) for p in face]) > 0.7       # accumulated log-odds: the rest outweighs
    cleared = build_grid(gt, scans, **kw, **grid_options(load_config(None, {}), 0.05))
    assert not any(_occupied(cleared, p) for p in face)             # the change rule: free since it left
    # the walls: every occupied cell of the accumulated grid away from the cart is occupied with the rule too
    t = kept.trinary()
    rr, cc = np.nonzero(t == 1)
    x, y = kept.origin[0] + (cc + 0.5) * 0.05, kept.origin[1] + (rr + 0.5) * 0.05
    away = np.hypot(x - 5.0, y - 3.6) > 0.9
    assert away.sum() > 400 and (cleared.trinary()[rr[away], cc[away]] == 1).all()


def test_dynamics_config_keys_work():
    cfg = load_config(None, {"dynamics": {"labels": True, "prior_weights": True, "window": 3, "stride": 2},
                             "matcher": {"persistence": {"radius": 0.1}}})
    assert (cfg.dynamics.labels, cfg.dynamics.prior_weights, cfg.dynamics.window) == (True, True, 3)
    with pytest.raises(ConfigError, match="dynamics.stride"):
        load_config(None, {"dynamics": {"stride": 0}})
    with pytest.raises(ConfigError, match="dynamics.bogus"):
        load_config(None, {"dynamics": {"bogus": 1}})


def test_prior_weights_and_labels_switches_change_the_run():
    world = _room(movers=[{"kind": "person", "path": [[3, 0.5], [3, 5.5]], "speed": 1.0},
                          {"kind": "person", "path": [[6, 5.5], [6, 0.5]], "speed": 1.3}])
    scans = to_scans(generate(world, replace(SimConfig(), duration=3.0), seed=6))
    off = run_scans(scans, load_config(None, {"dynamics": {"labels": False}}))
    assert off.labels is None and off.report.dynamic_labels is None
    on = run_scans(scans, load_config(None, {"dynamics": {"labels": False, "prior_weights": True}}))
    # the prior reaches the matcher: the front end's estimates move (slightly)
    assert not np.allclose(on.poses, off.poses, atol=1e-9)


def test_map_command_excludes_dynamic_returns_unless_told_to_keep_them(tmp_path):
    from rsm_graph.cli import main
    from rsm_graph.io.mapfile import read_pgm
    from rsm_graph.sim.simulate import write_log

    world = _room(movers=[{"kind": "person", "path": [[3.5, 3.0], [9.5, 3.0]], "speed": 0.5}],
                  route=((1.0, 3.0), (3.0, 3.0)))
    paths = write_log(generate(world, replace(SimConfig(), duration=3.0), seed=3), tmp_path, "room")
    common = [str(paths["log"]), str(paths["gt"]), "--frame", "laser"]
    assert main(["map", *common, "--out", str(tmp_path / "static")]) == 0
    assert main(["map", *common, "--out", str(tmp_path / "all"), "--keep-dynamic"]) == 0
    occupied = [int(np.count_nonzero(read_pgm(tmp_path / d / "map.pgm") == 0)) for d in ("static", "all")]
    assert occupied[0] < occupied[1]


def test_the_run_map_leaves_movers_out_by_default(tmp_path):
    from rsm_graph.io.mapfile import read_pgm

    # a person walking ahead of the robot, slower than it: the trail is not all seen free again
    world = _room(movers=[{"kind": "person", "path": [[3.5, 3.0], [9.5, 3.0]], "speed": 0.5}],
                  route=((1.0, 3.0), (3.0, 3.0)))
    scans = to_scans(generate(world, replace(SimConfig(), duration=3.0), seed=3))
    default = run_scans(scans, load_config(None, {"keyframes": {"distance": 0.2}}))
    assert default.labels is None and len(default.keyframe_labels) == len(default.keyframe_indices)
    assert sum(int(d.sum()) for d in default.keyframe_labels) > 20     # the person's returns
    every = run_scans(scans, load_config(None, {"keyframes": {"distance": 0.2}, "dynamics": {"static_map": False}}))
    assert every.keyframe_labels is None
    np.testing.assert_array_equal(default.poses, every.poses)          # the map's choice leaves the poses alone
    occupied = [int(np.count_nonzero(read_pgm(write_outputs(r, tmp_path / name) / "map.pgm") == 0))
                for r, name in ((default, "static"), (every, "all"))]
    assert occupied[0] < occupied[1]


def test_labels_are_the_filters_verdict_scan_by_scan():
    # label_scans gathers the evidence witness by witness; the definition is per labelled scan: a
    # one-scan PersistenceFilter of each neighbour k ± j·stride evaluates the scan's points, hits and
    # misses add up. Poses from noisy odometry, so that both hits and misses occur; a subset of scans
    # (the map's keyframes) and the log's ends (fewer neighbours) included
    from rsm_graph.frontend.persistence import PersistenceFilter, log_likelihood_ratio

    world = _room(movers=[{"kind": "person", "path": [[5, 5.5], [5, 0.5]], "speed": 1.2}])
    log = generate(world, replace(SimConfig(), duration=4.0), seed=3)
    scans = to_scans(log)
    rng = np.random.default_rng(0)
    poses = log.laser_truth() + rng.normal(0.0, [0.03, 0.03, 0.01], (len(scans), 3))
    cfg, window, stride = PersistenceConfig(), 4, 3
    only = list(range(0, len(scans), 2))
    got = label_scans(scans, poses, cfg, window, stride, only=only)
    dynamic = 0
    for k, flags in zip(only, got):
        pts = scans[k].points()
        hits, misses = np.zeros(len(pts), int), np.zeros(len(pts), int)
        for j in range(1, window + 1):
            for o in (k - j * stride, k + j * stride):
                if 0 <= o < len(scans):
                    f = PersistenceFilter(replace(cfg, window=1))
                    f.add(scans[o].points(), poses[o])
                    r = f.evaluate(pts, poses[k])
                    hits, misses = hits + r.hits, misses + r.misses
        want = np.zeros(len(scans[k].ranges), bool)
        want[np.flatnonzero(scans[k].valid)] = log_likelihood_ratio(hits, misses, cfg.p_static, cfg.p_dynamic) < cfg.tau
        assert np.array_equal(flags, want), k
        dynamic += int(want.sum())
    assert dynamic > 50 and len(got) == len(only)
