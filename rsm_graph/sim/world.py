"""Simulated worlds: static geometry, a default robot route and the moving bodies, from YAML or JSON.

A world file is a mapping with these keys (all optional except ``name``; lengths in metres, angles in
degrees)::

    name: warehouse
    segments:  [[x0, y0, x1, y1], ...]          # walls
    polylines: [{points: [[x, y], ...], closed: false}, ...]
    boxes:     [[cx, cy, w, h, yaw_deg], ...]   # racks, furniture, pallets
    circles:   [[cx, cy, r], ...]               # pillars, bins
    route:     [[x, y], ...]                    # default waypoints of the robot
    movers:    [{kind: person, ...}, ...]       # see rsm_graph.sim.movers

Everything reduces to the two arrays the ray caster takes (``segments`` (S, 4) and ``circles`` (C, 3)), so
other code (the scene-pair generator, the lidar) never needs to know about boxes or polylines.
Built-in worlds (``office``, ``warehouse``, ``corridor``) live in ``rsm_graph/sim/worlds/*.yaml``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import InputError
from .geometry import box_segments, polyline_segments

WORLDS_DIR = Path(__file__).with_name("worlds")
WORLD_KEYS = ("name", "description", "segments", "polylines", "boxes", "circles", "route", "movers")


def builtin_worlds() -> list[str]:
    """Names of the worlds shipped with the package."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class World:
    """Static geometry (ray-caster arrays), the robot's default route and the raw mover specifications."""

    name: str
    segments: np.ndarray                       # (S, 4) x0 y0 x1 y1
    circles: np.ndarray                        # (C, 3) cx cy r
    route: np.ndarray                          # (W, 2) waypoints, may be empty
    movers: tuple[Mapping[str, Any], ...] = ()  # parsed by rsm_graph.sim.movers.build_movers
    description: str = ""
    source: str = field(default="", compare=False)  # file it came from, for error messages

    def __post_init__(self):
        object.__setattr__(self, "segments", _frozen(np.reshape(self.segments, (-1, 4))))
        object.__setattr__(self, "circles", _frozen(np.reshape(self.circles, (-1, 3))))
        object.__setattr__(self, "route", _frozen(np.reshape(self.route, (-1, 2))))

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all static geometry."""
        xs = [self.segments[:, [0, 2]].ravel()]
        ys = [self.segments[:, [1, 3]].ravel()]
        if len(self.circles):
            xs += [self.circles[:, 0] - self.circles[:, 2], self.circles[:, 0] + self.circles[:, 2]]
            ys += [self.circles[:, 1] - self.circles[:, 2], self.circles[:, 1] + self.circles[:, 2]]
        x, y = np.concatenate(xs), np.concatenate(ys)
        return float(x.min()), float(y.min()), float(x.max()), float(y.max())

    def to_dict(self) -> dict:
        """A mapping that :func:`world_from_dict` turns back into an equal world (boxes flattened)."""
        return {"name": self.name, "description": self.description,
                "segments": self.segments.tolist(), "circles": self.circles.tolist(),
                "route": self.route.tolist(), "movers": [dict(m) for m in self.movers]}


def _rows(value, width: int, key: str, path: str, names: str) -> np.ndarray:
    """A list of numeric rows of a fixed width, or an InputError naming the key and the row."""
    if value is None:
        return np.zeros((0, width))
    if not isinstance(value, (list, tuple)):
        raise InputError(path, f"{key}: expected a list of [{names}] rows, got {type(value).__name__}")
    out = np.zeros((len(value), width))
    for i, row in enumerate(value):
        if (not isinstance(row, (list, tuple)) or len(row) != width
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)):
            raise InputError(path, f"{key}[{i}]: expected {width} numbers [{names}], got {row!r}")
        out[i] = row
    if not np.all(np.isfinite(out)):
        raise InputError(path, f"{key}: non-finite value")
    return out


def _legs_cross_segments(legs: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """(L, S) bool: route leg l properly intersects wall segment s (touching end points do not count)."""
    p, r = legs[:, None, :2], (legs[:, 2:] - legs[:, :2])[:, None, :]
    q, s = segments[None, :, :2], (segments[:, 2:] - segments[:, :2])[None, :, :]
    denom = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / denom
        u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / denom
    eps = 1e-9
    return (np.abs(denom) > 1e-12) & (t > eps) & (t < 1 - eps) & (u > eps) & (u < 1 - eps)


def _check_route(route: np.ndarray, segments: np.ndarray, circles: np.ndarray, path: str) -> None:
    """A route that drives through a wall or a pillar would put the laser inside the geometry."""
    if len(route) < 2:
        return
    legs = np.hstack([route[:-1], route[1:]])
    if len(segments):
        cross = _legs_cross_segments(legs, segments)
        if cross.any():
            leg, seg = map(int, np.argwhere(cross)[0])
            raise InputError(path, f"route: the leg from waypoint {leg} {route[leg].tolist()} to {leg + 1} "
                                   f"{route[leg + 1].tolist()} crosses wall segment {segments[seg].round(3).tolist()}")
    for i, (x0, y0, x1, y1) in enumerate(legs):
        d = np.array([x1 - x0, y1 - y0])
        u = np.clip(((circles[:, :2] - [x0, y0]) @ d) / max(d @ d, 1e-12), 0.0, 1.0)
        closest = np.array([x0, y0]) + u[:, None] * d
        inside = np.hypot(*(closest - circles[:, :2]).T) < circles[:, 2]
        if inside.any():
            c = circles[np.argmax(inside)]
            raise InputError(path, f"route: the leg from waypoint {i} to {i + 1} passes through the circle "
                                   f"{c.round(3).tolist()}")


def world_from_dict(data: Mapping[str, Any], path: str = "<world>") -> World:
    """Validate a world mapping (see the module docstring) and build the :class:`World`."""
    if not isinstance(data, Mapping):
        got = "an empty file" if data is None else type(data).__name__
        raise InputError(path, f"a world must be a mapping of keys ({', '.join(WORLD_KEYS)}), got {got}")
    unknown = sorted(set(data) - set(WORLD_KEYS))
    if unknown:
        raise InputError(path, f"unknown world key(s) {', '.join(unknown)}; valid keys: {', '.join(WORLD_KEYS)}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(path, "name: a non-empty string is required")
    segs = [_rows(data.get("segments"), 4, "segments", path, "x0, y0, x1, y1")]
    for i, pl in enumerate(data.get("polylines") or []):
        if not isinstance(pl, Mapping) or "points" not in pl:
            raise InputError(path, f"polylines[{i}]: expected a mapping with 'points' (and optional 'closed')")
        pts = _rows(pl["points"], 2, f"polylines[{i}].points", path, "x, y")
        if len(pts) < 2:
            raise InputError(path, f"polylines[{i}].points: need at least 2 points")
        segs.append(polyline_segments(pts, closed=bool(pl.get("closed", False))))
    for cx, cy, w, h, yaw in _rows(data.get("boxes"), 5, "boxes", path, "cx, cy, w, h, yaw_deg"):
        if w <= 0 or h <= 0:
            raise InputError(path, f"boxes: width and height must be > 0, got {w} x {h}")
        segs.append(box_segments(cx, cy, w, h, np.deg2rad(yaw)))
    circles = _rows(data.get("circles"), 3, "circles", path, "cx, cy, r")
    if np.any(circles[:, 2] <= 0):
        raise InputError(path, "circles: radius must be > 0")
    segments = np.vstack(segs)
    if len(segments) == 0 and len(circles) == 0:
        raise InputError(path, "the world has no geometry (segments, polylines, boxes or circles)")
    route = _rows(data.get("route"), 2, "route", path, "x, y")
    _check_route(route, segments, circles, path)
    movers = data.get("movers") or []
    if not isinstance(movers, list) or not all(isinstance(m, Mapping) for m in movers):
        raise InputError(path, "movers: expected a list of mappings")
    return World(name=name, segments=segments, circles=circles, route=route,
                 movers=tuple(dict(m) for m in movers), description=str(data.get("description", "")),
                 source=path)


def load_world(name_or_path: str | Path) -> World:
    """A built-in world by name (``warehouse``) or a world file (``.yaml``, ``.yml`` or ``.json``)."""
    text_name = str(name_or_path)
    path = WORLDS_DIR / f"{text_name}.yaml" if text_name in builtin_worlds() else Path(text_name)
    if not path.exists():
        raise InputError(path, f"no such world file (built-in worlds: {', '.join(builtin_worlds())})")
    if path.is_dir():
        raise InputError(path, "is a folder, expected a world file (.yaml or .json)")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(path, "not a text file (expected a YAML or JSON world)") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(path, f"invalid JSON: {exc.msg}", line=exc.lineno) from None
    else:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            raise InputError(path, f"invalid YAML: {getattr(exc, 'problem', None) or exc}",
                             line=mark.line + 1 if mark is not None else None) from None
    return world_from_dict(data, str(path))
