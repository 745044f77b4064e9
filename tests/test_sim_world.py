"""Worlds: built-ins load, shapes reduce to ray-caster arrays, bad world files fail with one clear line."""
import json
import subprocess
import sys

import numpy as np
import pytest

from rsm_graph.errors import InputError
from rsm_graph.sim.world import builtin_worlds, load_world, world_from_dict


def test_builtin_worlds_load_with_routes_and_movers():
    assert {"office", "warehouse", "corridor"} <= set(builtin_worlds())
    for name in builtin_worlds():
        w = load_world(name)
        assert w.segments.shape[1] == 4 and len(w.segments) >= 4
        assert len(w.route) >= 2 and len(w.movers) >= 1
        xmin, ymin, xmax, ymax = w.bounds()
        # every waypoint lies inside the walls
        assert np.all((w.route >= [xmin, ymin]) & (w.route <= [xmax, ymax]))


def test_box_becomes_four_sides_and_polyline_closes():
    w = world_from_dict({"name": "t", "boxes": [[1, 2, 4, 2, 90]],
                         "polylines": [{"points": [[0, 0], [1, 0], [1, 1]], "closed": True}]})
    tri, box = w.segments[:3], w.segments[3:]  # polylines come before boxes
    # a 4 x 2 box turned by 90°: spans 2 in x and 4 in y around (1, 2)
    assert np.allclose([box[:, [0, 2]].min(), box[:, [0, 2]].max()], [0, 2])
    assert np.allclose([box[:, [1, 3]].min(), box[:, [1, 3]].max()], [0, 4])
    assert len(tri) == 3 and np.allclose(tri[-1], [1, 1, 0, 0])


def test_world_arrays_are_read_only():
    w = load_world("corridor")
    with pytest.raises(ValueError):
        w.segments[0, 0] = 5.0


def test_json_world_round_trips(tmp_path):
    w = load_world("office")
    p = tmp_path / "office.json"
    p.write_text(json.dumps(w.to_dict()))
    w2 = load_world(p)
    assert np.array_equal(w.segments, w2.segments) and np.array_equal(w.circles, w2.circles)
    assert np.array_equal(w.route, w2.route) and list(w.movers) == list(w2.movers)


@pytest.mark.parametrize("data,needle", [
    ({"segments": [[0, 0, 1, 1]]}, "name"),
    ({"name": "x", "segment": [[0, 0, 1, 1]]}, "unknown world key(s) segment"),
    ({"name": "x", "segments": [[0, 0, 1]]}, "segments[0]: expected 4 numbers"),
    ({"name": "x", "circles": [[0, 0, -1]]}, "radius must be > 0"),
    ({"name": "x", "boxes": [[0, 0, 1, "a", 0]]}, "boxes[0]"),
    ({"name": "x"}, "no geometry"),
    ({"name": "x", "segments": [[5, -1, 5, 1]], "route": [[0, 0], [10, 0]]}, "route: the leg from waypoint 0"),
    ({"name": "x", "circles": [[5, 0.1, 0.3]], "route": [[0, 0], [10, 0]]}, "passes through the circle"),
])
def test_bad_world_names_the_key(data, needle):
    with pytest.raises(InputError) as exc:
        world_from_dict(data, "w.yaml")
    assert str(exc.value).startswith("w.yaml: ") and needle in str(exc.value)


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\nsegments: [[0, 0, 1, 1]\n")
    with pytest.raises(InputError) as exc:
        load_world(p)
    assert f"{p}:" in str(exc.value) and "invalid YAML" in str(exc.value)


def test_simulate_command_bad_world_is_one_line(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text("name: w\nsegments: [[0, 0, 1]]\n")
    proc = subprocess.run([sys.executable, "-m", "rsm_graph.cli", "simulate", str(p), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "segments[0]" in lines[0] and str(p) in lines[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["office", "warehouse", "corridor"])
def test_the_route_keeps_clear_of_walls_and_furniture(name):
    from rsm_graph.sim.motion import MotionConfig, follow_waypoints
    from rsm_graph.sim.movers import clear_of

    w = load_world(name)
    poses = follow_waypoints(w.route, MotionConfig())[::10]
    # a 0.3 m robot radius: never closer than that to static geometry
    for p in poses:
        seg_ok, cir_ok = clear_of(p[:2], w.segments, w.circles, 0.3)
        assert seg_ok.all() and cir_ok.all(), f"{name}: the robot at {p[:2]} touches static geometry"
