"""The occupancy grid's change rule: a cell hit while a body rested there, then passed clearly by later
scans, is free; grazing rays along a wall do not thin it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rsm_graph.io.clearing import clear_distances, clear_margin, incidence_sines
from rsm_graph.io.occupancy import build_grid
from rsm_graph.io.scan import make_scan
from rsm_graph.sim.geometry import box_segments, raycast

BEAMS = np.linspace(-math.pi, math.pi, 720, endpoint=False)


def _scan(pose, segments, stamp=0.0, noise=0.0, rng=None, circles=None):
    r, _ = raycast(np.asarray(pose[:2], float), BEAMS + pose[2], segments, circles, 30.0)
    if noise:
        r = r + rng.normal(0.0, noise, len(r))
    return make_scan(stamp, r, BEAMS[0], BEAMS[1] - BEAMS[0], 0.05, 30.0)


def test_incidence_of_a_flat_wall():
    # a wall at x = 2 seen from the origin: the beam at bearing a meets it at incidence 90° − |a|
    angles = np.radians(np.arange(-60.0, 61.0, 1.0))
    ranges = 2.0 / np.cos(angles)
    s = incidence_sines(ranges, angles, np.ones(len(angles), bool))
    np.testing.assert_allclose(s[2:-2], np.cos(angles[2:-2]), atol=0.02)
    # a lone return (no valid neighbour) and a beam without a return clear nothing near their end
    valid = np.zeros(len(angles), bool)
    valid[[10, 60, 61, 62]] = True
    d = clear_distances(ranges, angles, valid, 0.1)
    assert np.isinf(d[10]) and np.isinf(d[0]) and d[61] == pytest.approx(0.1 / np.cos(angles[61]), rel=0.05)
    # a depth jump: the neighbour on a far surface makes the estimate grazing, so the margin is long
    ranges2 = ranges.copy()
    ranges2[61:] += 3.0
    assert clear_distances(ranges2, angles, np.ones(len(angles), bool), 0.1)[60] > 1.0
    assert clear_margin(0.05, 0.02, 3.0) == pytest.approx(math.sqrt(2) * 0.05 + 0.06)


def test_body_that_rests_then_leaves_is_cleared_walls_kept():
    room = box_segments(5.0, 3.0, 10.0, 6.0)
    cart = box_segments(5.0, 4.2, 1.2, 0.8)
    rng = np.random.default_rng(2)
    # the robot drives along y = 1.5 and back; the cart stands at (5, 4.2) for the first 40 scans
    # (each sees it), then it is gone for the last 8 (too few to outweigh the rest in accumulated log-odds)
    xs = np.concatenate([np.linspace(1.0, 9.0, 40), np.linspace(9.0, 1.0, 8)])
    poses = np.column_stack([xs, np.full(len(xs), 1.5), np.zeros(len(xs))])
    scans = [_scan(p, np.vstack([room, cart]) if k < 40 else room, k, 0.01, rng) for k, p in enumerate(poses)]
    margin = clear_margin(0.05, 0.02, 3.0)
    old = build_grid(poses, scans, frame="laser")
    new = build_grid(poses, scans, frame="laser", clear_views=2, clear_margin=margin)
    face = [(x, 3.8 + 0.01) for x in np.arange(4.5, 5.55, 0.1)]

    def occupied(g, xy):
        return np.array([g.trinary()[tuple(g.world_to_cell(p)[0])] == 1 for p in xy])

    assert occupied(old, face).mean() > 0.8           # a long rest outweighs the passes that follow
    assert not occupied(new, face).any()              # the change rule trusts the evidence since
    # the walls: every wall cell the accumulated grid shows, the change rule shows too
    walls = (old.trinary() == 1) & ~_near(old, (5.0, 4.2), 0.8)
    assert walls.sum() > 400 and (new.trinary()[walls] == 1).all()


def test_body_that_arrives_and_stays_is_cleared_only_if_asked():
    room = box_segments(5.0, 3.0, 10.0, 6.0)
    cart = box_segments(5.0, 4.2, 1.2, 0.8)
    poses = np.column_stack([np.linspace(1.0, 9.0, 30), np.full(30, 1.5), np.zeros(30)])
    scans = [_scan(p, room if k < 10 else np.vstack([room, cart]), k) for k, p in enumerate(poses)]
    kw = dict(frame="laser", clear_views=2, clear_margin=0.13)
    cell = (5.0, 3.81)

    def occupied(g):
        return g.trinary()[tuple(g.world_to_cell(cell)[0])] == 1

    assert occupied(build_grid(poses, scans, **kw))                      # the latest state: there
    assert not occupied(build_grid(poses, scans, clear_earlier=True, **kw))  # not always there


def test_wall_seen_at_grazing_incidence_is_not_thinned():
    # a long corridor (1.6 m wide): far along it every beam meets the walls at a few degrees
    walls = np.array([[-1.0, 0.0, 40.0, 0.0], [-1.0, 1.6, 40.0, 1.6]])
    rng = np.random.default_rng(5)
    poses = np.column_stack([np.linspace(0.0, 20.0, 60), np.full(60, 0.8), np.zeros(60)])
    scans = [_scan(p, walls, k, 0.01, rng) for k, p in enumerate(poses)]
    old = build_grid(poses, scans, frame="laser")
    new = build_grid(poses, scans, frame="laser", clear_views=1, clear_margin=clear_margin(0.05, 0.02, 3.0))
    occ = old.trinary() == 1
    assert occ.sum() > 1000
    assert np.count_nonzero(occ & (new.trinary() != 1)) <= 0.01 * occ.sum()


def test_masked_hits_do_not_reset_and_bad_arguments():
    # a person (masked, dynamic) stepping into the cleared place does not bring the cart back
    room = box_segments(5.0, 3.0, 10.0, 6.0)
    cart = box_segments(5.0, 4.2, 1.2, 0.8)
    poses = np.column_stack([np.linspace(1.0, 9.0, 30), np.full(30, 1.5), np.zeros(30)])
    scans = [_scan(p, np.vstack([room, cart]) if k < 15 else room, k) for k, p in enumerate(poses)]
    scans[-1] = _scan(poses[-1], room, 29, circles=np.array([[5.0, 4.0, 0.22]]))
    masks = [None] * 30
    masks[-1] = np.zeros(len(BEAMS), bool)     # every return of the last scan labelled dynamic
    g = build_grid(poses, scans, frame="laser", hit_masks=masks, clear_views=2, clear_margin=0.13)
    assert g.trinary()[tuple(g.world_to_cell((5.0, 3.81))[0])] != 1
    with pytest.raises(ValueError, match="clear_views"):
        build_grid(poses, scans, frame="laser", clear_views=2)
    with pytest.raises(ValueError, match="clear_views"):
        build_grid(poses, scans, frame="laser", clear_views=-1, clear_margin=0.1)


def _near(grid, xy, radius):
    h, w = grid.shape
    rr, cc = np.mgrid[0:h, 0:w]
    x = grid.origin[0] + (cc + 0.5) * grid.resolution
    y = grid.origin[1] + (rr + 0.5) * grid.resolution
    return np.hypot(x - xy[0], y - xy[1]) < radius
