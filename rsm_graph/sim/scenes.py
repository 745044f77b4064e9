"""Two-scan scenes with a known true transform, for the matcher's tests and benchmarks.

* :func:`seed_scene` — the original two-scan example: a circle and two lines sampled as points, a
  pedestrian cluster that moves between the scans, true motion 12° and (0.35, −0.10), noise 0.02 m.
* :func:`scene_pair` — a ray-cast pair in a randomised room, warehouse or long corridor, with people and
  carts that move between the two scans, range noise, dropouts and a maximum range.

Both return a :class:`ScenePair` whose ``true_pose`` is target_T_source (maps source points into the
target frame), the quantity ``match_scans`` estimates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UsageError
from .. import se2
from .geometry import box_segments, polyline_segments, raycast

KINDS = ("room", "warehouse", "corridor")


@dataclass(frozen=True, eq=False)
class ScenePair:
    source: np.ndarray           # (N, 2) in the source scan frame, beam order
    target: np.ndarray           # (M, 2) in the target scan frame, beam order
    true_pose: np.ndarray        # target_T_source (x, y, θ)
    source_moving: np.ndarray    # (N,) bool: return from a moving body
    target_moving: np.ndarray    # (M,) bool
    kind: str = "seed"
    mover_fraction: float = 0.0  # share of source returns on movers
    axis: np.ndarray | None = None  # corridors: unit direction of the corridor in the target frame


def _sample_circle(rng, cx, cy, r, n):
    a = rng.uniform(0, 2 * np.pi, n)
    return np.c_[cx + r * np.cos(a), cy + r * np.sin(a)]


def _sample_segment(rng, p0, p1, n):
    u = rng.uniform(0, 1, n)[:, None]
    return np.asarray(p0) + u * (np.asarray(p1) - np.asarray(p0))


def seed_scene(seed: int = 0, noise: float = 0.02) -> ScenePair:
    """The seed's scene, reconstructed: static circle + two lines, a moving pedestrian cluster."""
    rng = np.random.default_rng(seed)
    static = np.vstack([
        _sample_circle(rng, 2.0, 1.5, 1.0, 120),
        _sample_segment(rng, (-3.0, -2.0), (5.0, -2.0), 160),
        _sample_segment(rng, (-3.0, -2.0), (-3.0, 4.0), 120),
    ])
    ped_t = rng.normal([-1.0, 1.0], 0.12, size=(25, 2))
    ped_s_world = ped_t + np.array([0.6, -0.4])     # the pedestrian walks between the scans
    true = np.array([0.35, -0.10, np.deg2rad(12.0)])
    inv = se2.inverse(true)
    tgt = np.vstack([static, ped_t]) + rng.normal(0, noise, (len(static) + 25, 2))
    static_s = static + rng.normal(0, noise, static.shape)
    src = se2.transform_points(inv, np.vstack([static_s, ped_s_world]))
    src[len(static):] += rng.normal(0, noise, (25, 2))
    moving_t = np.r_[np.zeros(len(static), bool), np.ones(25, bool)]
    return ScenePair(source=src, target=tgt, true_pose=true, source_moving=moving_t.copy(),
                     target_moving=moving_t, kind="seed", mover_fraction=25 / len(src))


# ----------------------------------------------------------------------------------------- worlds

@dataclass(frozen=True)
class World:
    segments: np.ndarray
    circles: np.ndarray
    free: np.ndarray    # (K, 2) candidate robot positions known to be in free space


def _room(rng) -> World:
    w, h = rng.uniform(5, 12), rng.uniform(4, 10)
    segs = [polyline_segments([[0, 0], [w, 0], [w, h], [0, h]], closed=True)]
    # an L-shaped alcove and some furniture make each room different
    if rng.random() < 0.6:
        x = rng.uniform(0.3 * w, 0.7 * w)
        segs.append(polyline_segments([[x, h], [x, h - rng.uniform(1, 0.4 * h)]]))
    circles = []
    for _ in range(rng.integers(1, 5)):
        cx, cy = rng.uniform(0.8, w - 0.8), rng.uniform(0.8, h - 0.8)
        if rng.random() < 0.5:
            segs.append(box_segments(cx, cy, rng.uniform(0.4, 1.5), rng.uniform(0.4, 1.0), rng.uniform(0, np.pi)))
        else:
            circles.append([cx, cy, rng.uniform(0.1, 0.3)])
    free = np.c_[rng.uniform(1.2, w - 1.2, 400), rng.uniform(1.2, h - 1.2, 400)]
    return World(np.vstack(segs), np.array(circles).reshape(-1, 3), free)


def _warehouse(rng) -> World:
    w, h = rng.uniform(20, 40), rng.uniform(15, 30)
    segs = [polyline_segments([[0, 0], [w, 0], [w, h], [0, h]], closed=True)]
    n_rows = int(rng.integers(2, 5))
    rack_len = rng.uniform(0.4, 0.7) * w
    x0 = rng.uniform(2, w - rack_len - 2)
    ys = np.linspace(4, h - 4, n_rows)
    for y in ys:
        n_sec = int(rng.integers(1, 4))
        sec = rack_len / n_sec
        for k in range(n_sec):
            segs.append(box_segments(x0 + (k + 0.5) * sec, y, sec - rng.uniform(0.8, 2.0), 1.0))
    circles = [[x, y, 0.2] for x in rng.uniform(2, w - 2, 6) for y in [rng.uniform(2, h - 2)]]
    lanes = (ys[:-1] + ys[1:]) / 2 if n_rows > 1 else np.array([2.0])
    free = np.c_[rng.uniform(x0, x0 + rack_len, 400), rng.choice(lanes, 400) + rng.uniform(-0.5, 0.5, 400)]
    return World(np.vstack(segs), np.array(circles).reshape(-1, 3), free)


def _corridor(rng) -> World:
    length, width = rng.uniform(90, 160), rng.uniform(1.6, 3.0)
    segs = polyline_segments([[0, 0], [length, 0]]), polyline_segments([[0, width], [length, width]])
    free = np.c_[rng.uniform(40, length - 40, 400), rng.uniform(0.5, width - 0.5, 400)]
    return World(np.vstack(segs), np.zeros((0, 3)), free)


_BUILDERS = {"room": _room, "warehouse": _warehouse, "corridor": _corridor}


def make_world(kind: str, rng) -> World:
    if kind not in _BUILDERS:
        raise UsageError(f"unknown scene kind {kind!r}; choose from {', '.join(KINDS)}")
    return _BUILDERS[kind](rng)


# ------------------------------------------------------------------------------------ the sensor

def scan(world: World, pose, movers_seg, movers_cir, beams: int, fov: float, max_range: float,
         noise: float, dropout: float, rng):
    """Ray-cast one scan from ``pose`` (world_T_laser): points in the laser frame and mover flags."""
    angles = np.linspace(-fov / 2, fov / 2, beams)
    segs = np.vstack([world.segments, movers_seg]) if len(movers_seg) else world.segments
    cirs = np.vstack([world.circles, movers_cir]) if len(movers_cir) else world.circles
    ranges, hit = raycast(pose[:2], angles + pose[2], segs, cirs, max_range)
    n_seg_static, n_seg = len(world.segments), len(segs)
    moving = ((hit >= n_seg_static) & (hit < n_seg)) | (hit >= n_seg + len(world.circles))
    ranges = ranges + rng.normal(0, noise, beams)
    ok = np.isfinite(ranges) & (ranges > 0.05) & (rng.random(beams) >= dropout)
    r, a = ranges[ok], angles[ok]
    return np.c_[r * np.cos(a), r * np.sin(a)], moving[ok]


def _one_mover(rng, centre, person: bool):
    """A person (circle) or cart (box) near ``centre``: its shape at the target and at the source scan."""
    a = rng.uniform(0, 2 * np.pi)
    d = rng.uniform(0.8, 4.0) if person else rng.uniform(2.0, 6.0)
    c = centre + d * np.array([np.cos(a), np.sin(a)])
    mv = (rng.uniform(0.3, 1.0) if person else rng.uniform(0.5, 1.5)) * _unit(rng, 1)[0]
    if person:
        r = rng.uniform(0.18, 0.3)
        return ("c", np.array([[*c, r]]), np.array([[*(c + mv), r]]))
    yaw, w, h = rng.uniform(0, np.pi), rng.uniform(0.6, 1.4), rng.uniform(0.4, 0.8)
    return ("s", box_segments(*c, w, h, yaw), box_segments(*(c + mv), w, h, yaw + rng.normal(0, 0.2)))


def _stack_movers(movers, which: int):
    segs = [m[which] for m in movers if m[0] == "s"]
    cirs = [m[which] for m in movers if m[0] == "c"]
    return (np.vstack(segs) if segs else np.zeros((0, 4)), np.vstack(cirs) if cirs else np.zeros((0, 3)))


def _clearance(world: World, xy) -> float:
    """Distance to the nearest obstacle seen all around; small (or inside a shape) means a bad pose."""
    ranges, _ = raycast(xy[:2], np.linspace(-np.pi, np.pi, 90, endpoint=False), world.segments,
                        world.circles, 1e3)
    return float(np.min(ranges)) if np.median(ranges) > 1.5 else 0.0


def _unit(rng, n):
    a = rng.uniform(0, 2 * np.pi, n)
    return np.c_[np.cos(a), np.sin(a)]


def scene_pair(kind: str, seed: int, mover_fraction: float = 0.0, beams: int = 361,
               fov: float = np.deg2rad(270.0), max_range: float = 30.0, noise: float = 0.01,
               dropout: float = 0.02, max_motion: tuple[float, float] = (0.5, np.deg2rad(15.0))) -> ScenePair:
    """A ray-cast pair in a random world of ``kind`` with movers adding about ``mover_fraction`` of the
    source returns (people and carts are added until the target share is reached)."""
    rng = np.random.default_rng(seed)
    world = make_world(kind, rng)
    for _ in range(100):   # both poses must be in the open (not inside furniture, not touching it)
        start = world.free[rng.integers(len(world.free))]
        pose_t = np.array([start[0], start[1], rng.uniform(-np.pi, np.pi)])
        d = rng.uniform(0, max_motion[0])
        a = rng.uniform(-np.pi, np.pi)
        motion = np.array([d * np.cos(a), d * np.sin(a), rng.uniform(-max_motion[1], max_motion[1])])
        pose_s = se2.compose(pose_t, motion)
        if _clearance(world, pose_t) > 0.5 and _clearance(world, pose_s) > 0.5:
            break
    params = dict(beams=beams, fov=fov, max_range=max_range, noise=noise, dropout=dropout)
    # add movers one at a time, rejecting any that overshoots the wanted share of source returns;
    # every trial scan reuses one noise seed so that only the movers differ between trials
    noise_seed = int(rng.integers(1 << 31))
    movers: list = []
    src, src_mov = scan(world, pose_s, *_stack_movers(movers, 2), rng=np.random.default_rng(noise_seed), **params)
    for _ in range(60):
        if not len(src) or src_mov.mean() >= mover_fraction - 0.03:
            break
        cand = movers + [_one_mover(rng, pose_s[:2], person=rng.random() < 0.7)]
        s2, m2 = scan(world, pose_s, *_stack_movers(cand, 2), rng=np.random.default_rng(noise_seed), **params)
        if len(s2) and m2.mean() <= mover_fraction + 0.05:
            movers, src, src_mov = cand, s2, m2
    m_t = _stack_movers(movers, 1)
    tgt, tgt_mov = scan(world, pose_t, *m_t, rng=rng, **params)
    return ScenePair(source=src, target=tgt, true_pose=se2.between(pose_t, pose_s),
                     source_moving=src_mov, target_moving=tgt_mov, kind=kind,
                     mover_fraction=float(src_mov.mean()) if len(src) else 0.0,
                     axis=se2.rot(-pose_t[2]) @ np.array([1.0, 0.0]) if kind == "corridor" else None)
