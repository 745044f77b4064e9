"""Moving bodies: path following, door cycle, crowd layout, stepping aside, bad specs."""
import numpy as np
import pytest

from rsm_graph.errors import InputError
from rsm_graph.sim.movers import Crowd, Door, Person, Vehicle, along_path, build_movers, mover_shapes

PATH = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0]])  # 6 m long


@pytest.mark.parametrize("s,mode,pos,heading", [
    (1.0, "pingpong", (1, 0), 0.0),
    (5.0, "pingpong", (4, 1), np.pi / 2),
    (7.0, "pingpong", (4, 1), -np.pi / 2),      # on the way back
    (11.0, "pingpong", (1, 0), np.pi),
    (12.0, "pingpong", (0, 0), 0.0),
    (6.5, "loop", (4 - 0.5 * 4 / np.hypot(4, 2), 2 - 0.5 * 2 / np.hypot(4, 2)), np.arctan2(-2, -4)),
])
def test_along_path(s, mode, pos, heading):
    p, h = along_path(PATH, s, mode)
    assert np.allclose(p, pos) and np.isclose(np.cos(h - heading), 1.0)


def test_person_and_vehicle_move_at_their_speed():
    person = Person(path=tuple(map(tuple, PATH)), speed=2.0)
    _, c = person.shapes(1.5)
    assert np.allclose(c, [[3.0, 0.0, person.radius]])
    cart = Vehicle(path=((0.0, 0.0), (10.0, 0.0)), speed=1.0, size=(2.0, 1.0))
    s, _ = cart.shapes(3.0)
    assert len(s) == 4 and np.allclose(s[:, [0, 2]].mean(), 3.0) and np.isclose(np.ptp(s[:, [0, 2]]), 2.0)


def test_door_cycle_closed_open_closed():
    door = Door(hinge=(0.0, 0.0), length=1.0, closed_deg=0.0, open_deg=90.0, period=10.0)
    assert door.opening(0.0) == 0.0 and door.opening(6.0) == 1.0 and door.opening(9.99) < 0.01
    assert 0.0 < door.opening(3.75) < 1.0
    seg, _ = door.shapes(6.0)
    assert np.allclose(seg, [[0, 0, 0, 1]], atol=1e-12)


def test_crowd_members_do_not_overlap_and_appear_only_in_their_window():
    crowd = Crowd(path=((0.0, 0.0), (20.0, 0.0)), count=12, spread=(3.0, 1.5), start=5.0, end=10.0)
    crowd = crowd.with_members(np.random.default_rng(1))
    assert len(crowd.offsets) == 12
    _, c = crowd.shapes(6.0)
    d = np.hypot(*(c[:, None, :2] - c[None, :, :2]).transpose(2, 0, 1))
    assert np.all(d[np.triu_indices(12, 1)] > 2 * crowd.radius)
    assert np.allclose(c[:, :2].mean(axis=0), [1.0, 0.0], atol=1.6)
    assert len(crowd.shapes(4.0)[1]) == 0 and len(crowd.shapes(10.5)[1]) == 0


def test_bodies_on_the_robot_step_aside():
    movers = (Person(path=((0.0, 0.0), (1.0, 0.0)), speed=0.0),
              Vehicle(path=((5.0, 0.0), (9.0, 0.0)), speed=0.0, size=(4.0, 2.0)),
              Person(path=((3.0, 3.0), (4.0, 3.0)), speed=0.0))
    segs, cirs, seg_moving, cir_moving = mover_shapes(movers, 0.0, robot_xy=(0.1, 0.0))
    assert np.allclose(cirs[:, :2], [[3.0, 3.0]]) and len(segs) == 4
    assert not seg_moving.any() and not cir_moving.any()  # speed 0: parked, not labelled as moving
    # a robot inside the vehicle's outline: the whole vehicle is gone
    segs, cirs, _, _ = mover_shapes(movers, 0.0, robot_xy=(5.0, 0.0))
    assert len(segs) == 0 and len(cirs) == 2


def test_build_movers_validates_each_spec():
    rng = np.random.default_rng(0)
    ms = build_movers([{"kind": "forklift", "path": [[0, 0], [1, 0]]}, {"kind": "door", "hinge": [1, 2]}], rng)
    assert ms[0].size == (2.2, 1.1) and isinstance(ms[1], Door)
    with pytest.raises(InputError, match=r"w.yaml: movers\[0\].kind"):
        build_movers([{"kind": "robot"}], rng, "w.yaml")
    with pytest.raises(InputError, match=r"movers\[0\].sped"):
        build_movers([{"kind": "person", "path": [[0, 0], [1, 0]], "sped": 1}], rng, "w.yaml")
    with pytest.raises(InputError, match=r"movers\[0\].path: need at least 2"):
        build_movers([{"kind": "cart", "path": [[0, 0]]}], rng, "w.yaml")


def test_only_bodies_in_motion_count_as_moving():
    parked = Vehicle(path=((0.0, 0.0), (10.0, 0.0)), speed=1.0, start=5.0)
    assert not parked.is_moving(4.0) and parked.is_moving(5.0)
    assert np.allclose(parked.shapes(4.0)[0], parked.shapes(0.0)[0])      # waits where it is
    assert np.isclose(parked.shapes(7.0)[0][:, [0, 2]].mean(), 2.0)       # then drives at its speed
    door = Door(period=10.0)
    assert not door.is_moving(1.0) and door.is_moving(3.75) and not door.is_moving(6.0)
    segs, cirs, seg_moving, _ = mover_shapes((parked, door), 6.0)
    assert list(seg_moving) == [True] * 4 + [False]


def test_relocated_box_jumps_between_poses():
    r = build_movers([{"kind": "relocated", "poses": [[1, 1, 0], [5, 1, 90]], "times": [30]}],
                     np.random.default_rng(0))[0]
    before, after = r.shapes(29.9)[0], r.shapes(30.0)[0]
    assert np.isclose(before[:, [0, 2]].mean(), 1.0) and np.isclose(after[:, [0, 2]].mean(), 5.0)
    assert not r.is_moving(30.0)
    with pytest.raises(InputError, match="N poses and N-1 times"):
        build_movers([{"kind": "relocated", "poses": [[1, 1, 0]], "times": [3]}], np.random.default_rng(0))
