"""Occupancy grid, map_server files and PNG: geometry pinned on a known room."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rsm_graph.errors import InputError
from rsm_graph.io.mapfile import FREE, OCCUPIED, UNKNOWN, read_map, read_pgm, write_map
from rsm_graph.io.occupancy import build_grid
from rsm_graph.io.plot import plot_trajectory_png
from rsm_graph.io.scan import make_scan
from rsm_graph.sim.geometry import box_segments, raycast


def _room_scans(poses, offset=(0.0, 0.0, 0.0), beams=720, max_range=30.0):
    """Scans of the inside of a 10 m × 6 m room centred at (2, 1), taken from laser poses."""
    from rsm_graph.se2 import compose

    walls = box_segments(2.0, 1.0, 10.0, 6.0)
    angles = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    scans = []
    for i, p in enumerate(poses):
        laser = compose(np.asarray(p, float), np.asarray(offset, float))
        r, _ = raycast(laser[:2], angles + laser[2], walls, None, max_range)
        scans.append(make_scan(float(i), r, angles[0], angles[1] - angles[0], 0.05, max_range,
                               odom=p, laser_offset=offset))
    return scans


def test_room_walls_occupied_inside_free_outside_unknown():
    poses = [(0.0, 0.0, 0.0), (3.0, 1.5, 1.0), (5.0, -0.5, -2.0)]
    offset = (0.3, 0.1, 0.5)
    grid = build_grid(poses, _room_scans(poses, offset), resolution=0.1, frame="base")
    tri = grid.trinary()

    def cell(x, y):
        r, c = grid.world_to_cell([[x, y]])[0]
        return tri[r, c]

    def near(x, y):  # the cell of (x, y) and its 8 neighbours: a hit on a wall line may fall either side
        r, c = grid.world_to_cell([[x, y]])[0]
        return tri[r - 1:r + 2, c - 1:c + 2]

    # walls at x = -3, x = 7, y = -2, y = 4
    for x, y in [(-3.0, 0.3), (7.0, 2.0), (1.0, -2.0), (4.0, 4.0)]:
        assert (near(x, y) == 1).any(), (x, y)
    assert (tri == 1).sum() < 2 * (100 + 60) * 2  # only the wall cells (two cells thick at most)
    for x, y in [(0.5, 0.5), (2.0, 1.0), (5.5, 3.0), (-2.0, -1.0)]:
        assert cell(x, y) == 0, (x, y)
    # beyond the walls nothing was seen
    for x, y in [(-3.6, 0.0), (7.6, 1.0), (2.0, 4.6)]:
        assert cell(x, y) == -1, (x, y)


def test_laser_offset_is_applied_in_base_frame():
    """A scan taken by a laser mounted 1 m ahead and turned 90° must land where the laser was."""
    offset = (1.0, 0.0, math.pi / 2)
    poses = [(0.0, 0.0, 0.0)]
    scans = _room_scans(poses, offset)
    as_base = build_grid(poses, scans, resolution=0.1, frame="base")
    from rsm_graph.se2 import compose

    as_laser = build_grid([compose(np.zeros(3), np.array(offset))], scans, resolution=0.1, frame="laser")
    assert np.array_equal(as_base.trinary(), as_laser.trinary())
    wrong = build_grid(poses, scans, resolution=0.1, frame="laser")
    assert not np.array_equal(wrong.trinary().shape, as_base.trinary().shape) or \
        not np.array_equal(wrong.trinary(), as_base.trinary())


def test_no_return_beams_leave_cells_unknown_unless_asked():
    s = make_scan(0.0, [np.inf, 2.0], 0.0, math.pi, 0.0, 10.0, odom=(0, 0, 0))
    g = build_grid([(0, 0, 0)], [s], resolution=0.1, margin=3.0)
    r, c = g.world_to_cell([[1.05, 0.05]])[0]
    assert g.trinary()[r, c] == -1
    r, c = g.world_to_cell([[-1.05, 0.05]])[0]
    assert g.trinary()[r, c] == 0
    g2 = build_grid([(0, 0, 0)], [s], resolution=0.1, no_return_free=True, max_range=3.0)
    r, c = g2.world_to_cell([[1.05, 0.05]])[0]
    assert g2.trinary()[r, c] == 0


def test_one_observation_per_cell_per_scan():
    """Many beams through the same cells in one scan must count once: one scan gives l_free, not n·l_free."""
    s = make_scan(0.0, np.full(50, 3.0), -0.01, 0.0004, 0.0, 10.0, odom=(0, 0, 0))
    g = build_grid([(0, 0, 0)], [s], resolution=0.1, l_free=-0.4)
    r, c = g.world_to_cell([[1.0, 0.0]])[0]
    assert g.log_odds[r, c] == pytest.approx(-0.4)


def test_map_files_round_trip_and_orientation(tmp_path):
    poses = [(0.0, 0.0, 0.0), (4.0, 2.0, 0.3)]
    grid = build_grid(poses, _room_scans(poses), resolution=0.1)
    write_map(grid, tmp_path / "m.pgm", tmp_path / "m.yaml")
    m = read_map(tmp_path / "m.yaml")
    assert m.resolution == 0.1 and m.origin == (grid.origin[0], grid.origin[1], 0.0)
    assert m.negate == 0 and m.occupied_thresh == 0.65 and m.free_thresh == 0.196
    assert np.array_equal(m.occupancy(), grid.trinary())
    assert set(np.unique(m.image)) <= {OCCUPIED, FREE, UNKNOWN}
    assert (tmp_path / "m.yaml").read_text().startswith("image: m.pgm\n")
    # an independent PGM reader sees the same pixels
    Image = pytest.importorskip("PIL.Image")
    with Image.open(tmp_path / "m.pgm") as im:
        assert im.mode == "L" and np.array_equal(np.asarray(im), m.image)


def test_map_pixel_of_a_known_hit(tmp_path):
    """ROS convention: world (x, y) is column (x − ox)/res and row H−1−(y − oy)/res from the image top."""
    hit = np.array([1.23, 0.57])
    s = make_scan(0.0, [float(np.hypot(*hit))], float(np.arctan2(hit[1], hit[0])), 0.0, 0.0, 10.0, odom=(0, 0, 0))
    grid = build_grid([(0, 0, 0)], [s], resolution=0.1)
    write_map(grid, tmp_path / "m.pgm", tmp_path / "m.yaml")
    m = read_map(tmp_path / "m.yaml")
    col = int(math.floor((hit[0] - m.origin[0]) / m.resolution))
    row = m.image.shape[0] - 1 - int(math.floor((hit[1] - m.origin[1]) / m.resolution))
    assert m.image[row, col] == OCCUPIED
    assert (m.image == OCCUPIED).sum() == 1


def test_pgm_and_yaml_errors(tmp_path):
    (tmp_path / "x.pgm").write_bytes(b"P2\n2 2\n255\n0 0 0 0\n")
    with pytest.raises(InputError, match="not a binary PGM"):
        read_pgm(tmp_path / "x.pgm")
    (tmp_path / "y.pgm").write_bytes(b"P5\n# c\n4 4\n255\n" + bytes(10))
    with pytest.raises(InputError, match="10 bytes, expected 4x4"):
        read_pgm(tmp_path / "y.pgm")
    (tmp_path / "m.yaml").write_text("image: y.pgm\nresolution: 0.1\n")
    with pytest.raises(InputError, match="missing key.*origin"):
        read_map(tmp_path / "m.yaml")


def test_png_written_atomically(tmp_path):
    poses = np.array([(0.0, 0.0, 0.0), (3.0, 1.5, 1.0)])
    grid = build_grid(poses, _room_scans(poses), resolution=0.1)
    out = tmp_path / "a.png"
    plot_trajectory_png(out, grid=grid, trajectories={"est": poses, "odom": poses + 0.1},
                        loop_closures=[((0, 0), (3, 1.5))], title="room")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]


def test_bad_arguments():
    s = _room_scans([(0, 0, 0)])
    with pytest.raises(ValueError, match="2 poses for 1 scans"):
        build_grid([(0, 0, 0), (1, 0, 0)], s)
    with pytest.raises(ValueError, match="exceeds"):
        build_grid([(0, 0, 0)], s, resolution=0.0001)


def test_plan_clips_stray_long_beams_before_coarsening():
    """A room with a few beams reaching 80 m (through a window, say): the stray rays would make the grid
    ~300× larger; the plan clips map rays at a range that fits and keeps the resolution."""
    import dataclasses

    from rsm_graph.io.occupancy import plan_grid

    poses = [(0.0, 0.0, 0.0), (3.0, 1.5, 1.0)]
    scans = []
    for s in _room_scans(poses, max_range=100.0):
        r = s.ranges.copy()
        r[::97] = 80.0
        scans.append(dataclasses.replace(s, ranges=r, valid=r > 0.05))
    cap = 200_000
    with pytest.raises(ValueError, match="exceeds"):
        build_grid(poses, scans, resolution=0.05, frame="laser", max_cells=cap)
    plan = plan_grid(poses, scans, resolution=0.05, frame="laser", max_cells=cap)
    assert plan.resolution == 0.05 and "clipped" in plan.note
    median = float(np.median([np.median(s.ranges) for s in scans]))
    assert median <= plan.max_range < 80.0
    grid = build_grid(poses, scans, resolution=plan.resolution, frame="laser", max_range=plan.max_range,
                      max_cells=cap)
    assert grid.log_odds.size <= cap
    r, c = grid.world_to_cell([[7.0 - 0.02, 1.0]])[0]  # the room's right wall is still drawn
    assert grid.trinary()[r, c] == 1
    wide = plan_grid([(0.0, 0.0, 0.0), (600.0, 400.0, 0.0)], _room_scans([(0, 0, 0), (0, 0, 0)]),
                     resolution=0.05, frame="laser", max_cells=cap)
    assert wide.resolution > 0.05 and "coarsened" in wide.note
    assert plan_grid(poses[:1], _room_scans(poses[:1]), resolution=0.05, max_cells=cap).note == ""
