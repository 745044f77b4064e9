"""Moving bodies: people, carts and forklifts following paths, doors that open and close, and a crowd.

Each mover is a frozen dataclass with ``shapes(t) -> (segments (k, 4), circles (m, 3))``: its geometry in
world coordinates at time ``t`` (seconds since the start of the log), in the ray caster's format, and
``is_moving(t)``: whether it is in motion then. Returns from a body in motion are what the simulator
labels as mover hits; a parked vehicle, a door at rest or a pallet that was moved between visits
(``relocated``) change the world without moving while seen, and are not labelled. World
files describe movers as mappings (``kind`` plus the fields of the classes below), validated by
:func:`build_movers` through :func:`rsm_graph.config.from_dict` so a typo names the key and the mover.

Path movers travel along a polyline at constant speed, back and forth (``mode: pingpong``) or round it
(``mode: loop``), starting ``phase`` metres along it.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from ..config import from_dict
from ..errors import ConfigError, InputError, UsageError
from .geometry import box_segments

_EMPTY_SEG = np.zeros((0, 4))
_EMPTY_CIR = np.zeros((0, 3))


def along_path(points: np.ndarray, s: float, mode: str = "pingpong") -> tuple[np.ndarray, float]:
    """Position and heading after travelling ``s`` metres along the polyline ``points`` (W, 2).

    ``pingpong`` reverses at the ends (heading flips too); ``loop`` closes the polyline.
    """
    pts = np.asarray(points, dtype=float)
    if mode == "loop":
        pts = np.vstack([pts, pts[:1]])
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    total = float(lengths.sum())
    if total <= 0:
        return pts[0].copy(), 0.0
    backwards = False
    if mode == "loop":
        s = s % total
    else:
        s = s % (2.0 * total)
        if s > total:
            s, backwards = 2.0 * total - s, True
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lengths) - 1))
    frac = (s - cum[i]) / lengths[i] if lengths[i] > 0 else 0.0
    pos = pts[i] + frac * seg[i]
    heading = float(np.arctan2(seg[i, 1], seg[i, 0]))
    if backwards:
        heading = float(np.arctan2(-seg[i, 1], -seg[i, 0]))
    return pos, heading


def _path_field(help_text: str):
    return field(default=(), metadata=dict(help=help_text))


@dataclass(frozen=True)
class Person:
    """A walking person: a circle (torso/legs at scan height) moving along a path."""

    path: tuple[tuple[float, float], ...] = _path_field("waypoints [[x, y], ...] of the walk")
    speed: float = field(default=1.2, metadata=dict(min=0.0, max=5.0, help="walking speed (m/s)"))
    radius: float = field(default=0.22, metadata=dict(min=0.05, max=1.0, help="body radius (m)"))
    mode: Literal["pingpong", "loop"] = field(default="pingpong", metadata=dict(help="path traversal"))
    phase: float = field(default=0.0, metadata=dict(help="metres along the path at t = 0"))
    start: float = field(default=0.0, metadata=dict(min=0.0, help="waits at its start until this time (s)"))

    def is_moving(self, t: float) -> bool:
        return self.speed > 0 and t >= self.start

    def shapes(self, t: float):
        pos, _ = along_path(np.asarray(self.path), self.phase + self.speed * max(t - self.start, 0.0), self.mode)
        return _EMPTY_SEG, np.array([[pos[0], pos[1], self.radius]])


@dataclass(frozen=True)
class Vehicle:
    """A cart or forklift: a w×h rectangle driving along a path, its long side along the motion."""

    path: tuple[tuple[float, float], ...] = _path_field("waypoints [[x, y], ...] of the drive")
    speed: float = field(default=1.5, metadata=dict(min=0.0, max=10.0, help="speed (m/s)"))
    size: tuple[float, float] = field(default=(1.2, 0.8), metadata=dict(help="length and width (m)"))
    mode: Literal["pingpong", "loop"] = field(default="pingpong", metadata=dict(help="path traversal"))
    phase: float = field(default=0.0, metadata=dict(help="metres along the path at t = 0"))
    start: float = field(default=0.0, metadata=dict(min=0.0, help="parked at its start until this time (s)"))

    def is_moving(self, t: float) -> bool:
        return self.speed > 0 and t >= self.start

    def shapes(self, t: float):
        s = self.phase + self.speed * max(t - self.start, 0.0)
        pos, heading = along_path(np.asarray(self.path), s, self.mode)
        return box_segments(pos[0], pos[1], self.size[0], self.size[1], heading), _EMPTY_CIR


@dataclass(frozen=True)
class Door:
    """A door leaf (a segment) swinging about its hinge: closed, opening, open, closing, every period."""

    hinge: tuple[float, float] = field(default=(0.0, 0.0), metadata=dict(help="hinge position [x, y]"))
    length: float = field(default=1.0, metadata=dict(min=0.1, max=5.0, help="leaf length (m)"))
    closed_deg: float = field(default=0.0, metadata=dict(help="leaf direction when closed (deg)"))
    open_deg: float = field(default=90.0, metadata=dict(help="leaf direction when open (deg)"))
    period: float = field(default=20.0, metadata=dict(min=1.0, help="open/close cycle (s)"))
    phase: float = field(default=0.0, metadata=dict(help="seconds into the cycle at t = 0"))

    def opening(self, t: float) -> float:
        """0 closed … 1 open: closed for 30 % of the cycle, 15 % swinging, 40 % open, 15 % swinging."""
        u = ((t + self.phase) % self.period) / self.period
        if u < 0.30:
            return 0.0
        if u < 0.45:
            return 0.5 - 0.5 * np.cos(np.pi * (u - 0.30) / 0.15)
        if u < 0.85:
            return 1.0
        return 0.5 + 0.5 * np.cos(np.pi * (u - 0.85) / 0.15)

    def is_moving(self, t: float) -> bool:
        return 0.0 < self.opening(t) < 1.0

    def shapes(self, t: float):
        a = np.deg2rad(self.closed_deg + self.opening(t) * (self.open_deg - self.closed_deg))
        hx, hy = self.hinge
        return np.array([[hx, hy, hx + self.length * np.cos(a), hy + self.length * np.sin(a)]]), _EMPTY_CIR


@dataclass(frozen=True)
class Crowd:
    """A group of people walking together along a path, present between ``start`` and ``end`` seconds.

    Members keep fixed offsets (drawn from the simulation seed) within a ``spread`` = [along, across] box
    around the group's centre, with a small individual sway, so the group occludes a large share of
    the beams of a robot next to or behind it.
    """

    path: tuple[tuple[float, float], ...] = _path_field("waypoints [[x, y], ...] of the group's centre")
    speed: float = field(default=1.0, metadata=dict(min=0.0, max=5.0, help="walking speed (m/s)"))
    count: int = field(default=10, metadata=dict(min=1, max=200, help="number of people"))
    spread: tuple[float, float] = field(default=(3.0, 1.5), metadata=dict(help="group size along/across (m)"))
    radius: float = field(default=0.22, metadata=dict(min=0.05, max=1.0, help="body radius (m)"))
    mode: Literal["pingpong", "loop"] = field(default="pingpong", metadata=dict(help="path traversal"))
    phase: float = field(default=0.0, metadata=dict(help="metres along the path at start"))
    start: float = field(default=0.0, metadata=dict(min=0.0, help="time the crowd appears (s)"))
    end: float = field(default=1e9, metadata=dict(min=0.0, help="time the crowd leaves (s)"))
    offsets: tuple[tuple[float, float, float], ...] = field(
        default=(), metadata=dict(help="per-member (along, across, sway phase); drawn from the seed if empty"))

    def with_members(self, rng: np.random.Generator) -> "Crowd":
        """Place the members without overlaps (rejection sampling in the spread box)."""
        along, across = self.spread
        placed: list[tuple[float, float, float]] = []
        for _ in range(200 * self.count):
            if len(placed) == self.count:
                break
            a, c = rng.uniform(-along / 2, along / 2), rng.uniform(-across / 2, across / 2)
            if all(np.hypot(a - p[0], c - p[1]) > 2.1 * self.radius for p in placed):
                placed.append((float(a), float(c), float(rng.uniform(0, 2 * np.pi))))
        return replace(self, offsets=tuple(placed))

    def is_moving(self, t: float) -> bool:
        return self.speed > 0 and self.start <= t <= self.end

    def shapes(self, t: float):
        if not (self.start <= t <= self.end) or not self.offsets:
            return _EMPTY_SEG, _EMPTY_CIR
        pos, heading = along_path(np.asarray(self.path), self.phase + self.speed * (t - self.start), self.mode)
        off = np.asarray(self.offsets)
        c, s = np.cos(heading), np.sin(heading)
        sway = 0.05 * np.sin(2 * np.pi * 0.9 * t + off[:, 2])  # people don't walk in lockstep
        along, across = off[:, 0], off[:, 1] + sway
        x = pos[0] + c * along - s * across
        y = pos[1] + s * along + c * across
        return _EMPTY_SEG, np.column_stack([x, y, np.full(len(off), self.radius)])


@dataclass(frozen=True)
class Relocated:
    """A pallet (or any box) that is moved while the robot is elsewhere: at ``poses[i]`` from
    ``times[i-1]`` to ``times[i]``. The world a loop closure revisits is no longer the world it mapped."""

    poses: tuple[tuple[float, float, float], ...] = field(default=(), metadata=dict(
        help="successive [cx, cy, yaw_deg] of the box"))
    times: tuple[float, ...] = field(default=(), metadata=dict(help="times (s) at which it moves to the next pose"))
    size: tuple[float, float] = field(default=(1.2, 0.8), metadata=dict(help="width and depth (m)"))

    def __post_init__(self):
        if len(self.poses) < 1 or len(self.times) != len(self.poses) - 1:
            raise UsageError("relocated: need N poses and N-1 times")
        if list(self.times) != sorted(self.times):
            raise UsageError("relocated: times must increase")

    def is_moving(self, t: float) -> bool:
        return False

    def shapes(self, t: float):
        cx, cy, yaw = self.poses[int(np.searchsorted(self.times, t, side="right"))]
        return box_segments(cx, cy, self.size[0], self.size[1], np.deg2rad(yaw)), _EMPTY_CIR


KINDS = {"person": Person, "cart": Vehicle, "forklift": Vehicle, "door": Door, "crowd": Crowd,
         "relocated": Relocated}


def build_movers(specs, rng: np.random.Generator, source: str = "<world>") -> tuple:
    """Mover objects from a world's ``movers`` mappings; crowd members are drawn from ``rng``."""
    movers = []
    for i, spec in enumerate(specs):
        where = f"movers[{i}]"
        spec = dict(spec)
        kind = spec.pop("kind", None)
        if kind not in KINDS:
            raise InputError(source, f"{where}.kind: expected one of {', '.join(KINDS)}, got {kind!r}")
        if kind == "forklift":
            spec.setdefault("size", [2.2, 1.1])
            spec.setdefault("speed", 1.8)
        try:
            mover = from_dict(KINDS[kind], spec, where)
        except ConfigError as exc:
            raise InputError(source, str(exc)) from None
        if hasattr(mover, "path") and len(mover.path) < 2:
            raise InputError(source, f"{where}.path: need at least 2 waypoints")
        if isinstance(mover, Crowd):
            mover = mover.with_members(rng)
        movers.append(mover)
    return tuple(movers)


def mover_shapes(movers, t: float, robot_xy=None, clearance: float = 0.45):
    """All movers' geometry at time t: (segments, circles, segment in motion?, circle in motion?).

    With ``robot_xy``, bodies that would overlap the robot (within ``clearance`` of its centre) are left
    out for that instant: real people and vehicles step aside, and rays must not start inside a body.
    A person of a crowd steps aside alone; a vehicle or door leaf goes as a whole.
    """
    segs, cirs, seg_moving, cir_moving = [_EMPTY_SEG], [_EMPTY_CIR], [], []
    for k, m in enumerate(movers):
        s, c = m.shapes(t)
        if robot_xy is not None:
            seg_ok, cir_ok = clear_of(robot_xy, s, c, clearance)
            if len(s) and (not seg_ok.all() or _inside(robot_xy, s)):
                s = _EMPTY_SEG
            c = c[cir_ok]
        segs.append(s)
        cirs.append(c)
        moving = m.is_moving(t)
        seg_moving += [moving] * len(s)
        cir_moving += [moving] * len(c)
    return np.vstack(segs), np.vstack(cirs), np.asarray(seg_moving, dtype=bool), np.asarray(cir_moving, dtype=bool)


def _inside(point, segments: np.ndarray) -> bool:
    """Even-odd test of ``point`` against the closed outline ``segments`` (a single door leaf: never)."""
    if len(segments) < 3:
        return False
    x, y = float(point[0]), float(point[1])
    x0, y0, x1, y1 = segments.T
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return bool(np.count_nonzero(crosses & (xc > x)) % 2)


def clear_of(point, segments: np.ndarray, circles: np.ndarray, clearance: float):
    """Masks of the shapes that stay more than ``clearance`` away from ``point``."""
    p = np.asarray(point, dtype=float)
    cir_ok = np.hypot(circles[:, 0] - p[0], circles[:, 1] - p[1]) > circles[:, 2] + clearance
    a, b = segments[:, :2], segments[:, 2:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(axis=1), 1e-12)
    u = np.clip(((p - a) * ab).sum(axis=1) / denom, 0.0, 1.0)
    closest = a + u[:, None] * ab
    seg_ok = np.hypot(closest[:, 0] - p[0], closest[:, 1] - p[1]) > clearance
    return seg_ok, cir_ok
