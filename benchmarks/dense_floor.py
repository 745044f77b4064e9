"""A dense simulated floor for the speed benchmark: 30 × 30 m, a 3 × 3 grid of 10 m rooms joined by
doorways, furniture in the room corners, and a long random tour from room to room (many revisits).

    world = floor()                  # the static world (rsm_graph.sim World, validated route)
    log = dense_log(minutes=45)      # 5 Hz scans along the tour (rsm_graph.sim.simulate.SimLog)

The tour is a seeded random walk over the rooms: a random point in the room's middle, the doorway to a
random neighbour, a random point in that room, and so on; every log of the same seed follows the same tour,
so a shorter log drives the first part of a longer one (the linear-cost curve compares like with like).
"""
from __future__ import annotations

import numpy as np

SIDE, ROOMS, DOOR = 30.0, 3, 1.2  # floor side (m), rooms per side, doorway width (m)


def _walls() -> list[list[float]]:
    room = SIDE / ROOMS
    segs = [[0, 0, SIDE, 0], [SIDE, 0, SIDE, SIDE], [SIDE, SIDE, 0, SIDE], [0, SIDE, 0, 0]]
    for k in range(1, ROOMS):
        c = k * room
        for r in range(ROOMS):  # wall at x = c (and y = c) between rooms, a doorway in each room's stretch
            lo, hi, mid = r * room, (r + 1) * room, (r + 0.5) * room
            segs += [[c, lo, c, mid - DOOR / 2], [c, mid + DOOR / 2, c, hi],
                     [lo, c, mid - DOOR / 2, c], [mid + DOOR / 2, c, hi, c]]
    return segs


def _furniture(rng) -> list[list[float]]:
    """A box in two random corners of every room, so rooms look alike but not the same."""
    room = SIDE / ROOMS
    boxes = []
    for r in range(ROOMS):
        for c in range(ROOMS):
            x0, y0 = c * room, r * room
            for corner in rng.choice(4, size=2, replace=False):
                cx = x0 + (1.4 if corner in (0, 3) else room - 1.4)
                cy = y0 + (1.4 if corner in (0, 1) else room - 1.4)
                w, h = rng.uniform(0.6, 1.4, size=2)
                boxes.append([float(cx), float(cy), float(w), float(h), float(rng.uniform(-30, 30))])
    return boxes


def _tour(rng, legs: int) -> list[list[float]]:
    room = SIDE / ROOMS
    r, c = 1, 1
    pts = []

    def inside(rr, cc):
        return [float(cc * room + rng.uniform(3.0, room - 3.0)), float(rr * room + rng.uniform(3.0, room - 3.0))]

    pts.append(inside(r, c))
    for _ in range(legs):
        moves = [(dr, dc) for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)) if 0 <= r + dr < ROOMS and 0 <= c + dc < ROOMS]
        dr, dc = moves[rng.integers(len(moves))]
        if dc:  # doorway in the wall x = wall, at the room row's middle
            wall, y = (c + (dc > 0)) * room, (r + 0.5) * room
            pts += [[wall - dc * 1.0, y], [wall + dc * 1.0, y]]
        else:
            wall, x = (r + (dr > 0)) * room, (c + 0.5) * room
            pts += [[x, wall - dr * 1.0], [x, wall + dr * 1.0]]
        r, c = r + dr, c + dc
        pts.append(inside(r, c))
    return pts


def floor(seed: int = 0, legs: int = 2000):
    from rsm_graph.sim.world import world_from_dict

    rng = np.random.default_rng(seed)
    return world_from_dict({"name": "dense-floor", "description": "30 x 30 m, 3 x 3 rooms with doorways",
                            "segments": _walls(), "boxes": _furniture(rng),
                            "route": _tour(rng, legs)}, "<dense floor>")


def dense_log(minutes: float, seed: int = 0, rate_hz: float = 5.0, speed: float = 0.4):
    """``minutes`` of 5 Hz scans along the floor's tour (no moving bodies)."""
    from rsm_graph.sim.lidar import LidarConfig
    from rsm_graph.sim.motion import MotionConfig
    from rsm_graph.sim.simulate import SimConfig, generate

    cfg = SimConfig(duration=60.0 * minutes, movers=False, lidar=LidarConfig(rate_hz=rate_hz),
                    motion=MotionConfig(speed=speed))
    return generate(floor(seed), cfg, seed)
