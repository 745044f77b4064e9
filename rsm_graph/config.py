"""The configuration of a run: its schema (:class:`PipelineConfig`, one frozen dataclass per section), the
loader (:func:`load_config`) and the machinery that builds and validates them.

The section classes live beside the code they configure (``tracking.preprocess.PreprocessConfig``,
``frontend.config.MatchConfig``, ``backend.loop_closure.LoopClosureConfig``, …); the root schema below
names them all, so this file is the one place that lists every config key.

Typed configuration: frozen dataclasses built from plain dicts (YAML) and validated once, at the edge.

Every config section is a frozen dataclass whose fields carry type hints. :func:`from_dict` builds one
from a mapping and rejects unknown keys (listing the valid ones), wrong types and values outside a
field's ``choices`` / ``min`` / ``max`` metadata, naming the dotted key path in the error. Code past the
edge can then trust the object and never re-validate.

    @dataclass(frozen=True)
    class KeyframeConfig:
        distance: float = field(default=0.2, metadata=dict(min=0, help="metres travelled"))
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal, Mapping, TypeVar, get_args, get_origin, get_type_hints

from .errors import ConfigError, RsmError

T = TypeVar("T")


def _type_name(tp) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if tp is type(None):
        return "null"
    if origin in (tuple, list):
        return f"list of {_type_name(get_args(tp)[0])}" if get_args(tp) else "list"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp, where: str):
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(repr(a) for a in get_args(tp))}")
        return value
    if origin in (typing.Union, types.UnionType):
        errors = []
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping of {tp.__name__} keys, got {value!r}")
        return from_dict(tp, value, where)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        out = [_convert(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):  # YAML's .nan / .inf: no setting means "infinitely much"
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    return value


def _check_range(value, f: dataclasses.Field, where: str) -> None:
    md = f.metadata
    if value is None or isinstance(value, (bool, str, tuple, list)) or dataclasses.is_dataclass(value):
        return
    if "min" in md and value < md["min"]:
        raise ConfigError(f"{where}: {value!r} is below the minimum {md['min']}")
    if "max" in md and value > md["max"]:
        raise ConfigError(f"{where}: {value!r} is above the maximum {md['max']}")
    if md.get("positive") and not value > 0:
        raise ConfigError(f"{where}: must be > 0, got {value!r}")


def from_dict(cls: type[T], data: Mapping[str, Any] | None, where: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``, validating keys, types and ranges."""
    data = dict(data or {})
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        prefix = f"{where}." if where else ""
        raise ConfigError(
            f"unknown config key{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(prefix + k for k in unknown)}; valid keys{' of ' + where if where else ''}: "
            f"{', '.join(sorted(fields))}")
    kwargs = {}
    for name, value in data.items():
        key = f"{where}.{name}" if where else name
        converted = _convert(value, hints[name], key)
        _check_range(converted, fields[name], key)
        kwargs[name] = converted
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where or cls.__name__}: {exc}") from None


def to_dict(obj) -> dict:
    """The plain-dict form of a config (for report.json and for writing a YAML back)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def load_yaml(path: str | Path) -> dict:
    """Read a YAML mapping, turning syntax errors into one-line errors that name the file and line."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{line}: invalid YAML: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: the config must be a mapping of keys, got {type(data).__name__}")
    return dict(data)


def describe(cls, prefix: str = "") -> list[tuple[str, str, Any, str]]:
    """(key, type, default, help) for every leaf key: the source of the README's config reference."""
    rows = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, key + "."))
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        rows.append((key, _type_name(tp), default, f.metadata.get("help", "")))
    return rows


# ---- the schema -----------------------------------------------------------------------------------

from .backend.edge_policy import EdgePolicyConfig  # noqa: E402
from .backend.loop_closure import LoopClosureConfig  # noqa: E402
from .backend.odometry import OdometryConfig  # noqa: E402
from .backend.optimize import BackendConfig  # noqa: E402
from .frontend.config import MatchConfig  # noqa: E402
from .tracking.decision import MotionPriorConfig  # noqa: E402
from .tracking.dynamics import DynamicsConfig  # noqa: E402
from .tracking.keyframes import KeyframeConfig  # noqa: E402
from .tracking.preprocess import PreprocessConfig  # noqa: E402
from .tracking.submap import SubmapConfig  # noqa: E402


@dataclasses.dataclass(frozen=True)
class OutputConfig:
    map_resolution: float = dataclasses.field(default=0.05, metadata=dict(
        positive=True, help="metres per occupancy-grid cell"))
    map: bool = dataclasses.field(default=True, metadata=dict(help="write map.pgm + map.yaml"))
    png: bool = dataclasses.field(default=True, metadata=dict(
        help="write trajectory.png (map, trajectory, loop closures, 95 % position ellipses)"))
    html: bool = dataclasses.field(default=True, metadata=dict(
        help="write report.html (one self-contained page: map, loop closures, timeline of the matches)"))


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Facts about the log's sensors (the only things a per-log config may state)."""
    scan_topic: str | None = dataclasses.field(default=None, metadata=dict(
        help="bag topic or CARMEN laser message to read (null: found automatically)"))
    odom_topic: str | None = dataclasses.field(default=None, metadata=dict(
        help="bag odometry topic (null: automatic)"))
    beam_spacing_deg: float | None = dataclasses.field(default=None, metadata=dict(
        positive=True, help="override the stored beam spacing in degrees (null: as stored in the log)"))
    range_max: float | None = dataclasses.field(default=None, metadata=dict(
        positive=True, help="override the stored maximum range in metres (readings at/above it mean no return)"))
    laser_offset: tuple[float, float, float] | None = dataclasses.field(default=None, metadata=dict(
        help="override base_T_laser as [x m, y m, theta deg] (null: from the log, e.g. /tf_static)"))
    scan_duration: float | None = dataclasses.field(default=None, metadata=dict(
        min=0.0, help="seconds from a scan's first to its last beam; scans with a duration > 0 are de-skewed "
                      "with the laser's velocity (wheel odometry, else the front end's last motion); null: as "
                      "the log records it (ROS time_increment; CARMEN logs and many old bags record none); "
                      "0: no de-skewing"))
    check_stamps: bool = dataclasses.field(default=True, metadata=dict(
        help="reject a log whose scan stamps repeat or go backwards; false for logs without a usable clock "
             "(some SLAM-corrected CARMEN logs), which are then taken in file order"))


def _section(cls, what: str):
    return dataclasses.field(default_factory=cls, metadata=dict(help=what))


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    sensor: SensorConfig = _section(SensorConfig, "sensor facts of the log")
    preprocess: PreprocessConfig = _section(PreprocessConfig, "scan preprocessing")
    keyframes: KeyframeConfig = _section(KeyframeConfig, "keyframe selection")
    submap: SubmapConfig = _section(SubmapConfig, "local submap for matching")
    nonkeyframes: Literal["match", "interpolate"] = dataclasses.field(default="match", metadata=dict(
        help="match: every scan is matched to the keyframe submap; interpolate: non-keyframe poses come from "
             "odometry between the optimised keyframes (faster, less accurate)"))
    matcher: MatchConfig = _section(MatchConfig, "scan matcher (front end)")
    dynamics: DynamicsConfig = _section(DynamicsConfig, "moving objects: persistence labels, prior weights, static map")
    odometry: OdometryConfig = _section(OdometryConfig, "wheel-odometry factors")
    edge_policy: EdgePolicyConfig = _section(EdgePolicyConfig, "edge policy")
    motion_prior: MotionPriorConfig = _section(MotionPriorConfig, "choosing among candidate alignments with the "
                                                                  "odometry's prediction")
    loop_closure: LoopClosureConfig = _section(LoopClosureConfig, "loop closures")
    backend: BackendConfig = _section(BackendConfig, "optimiser and kernel")
    output: OutputConfig = _section(OutputConfig, "output files")
    workers: int | None = dataclasses.field(default=1, metadata=dict(
        min=1, help="processes for the work that runs side by side (loop candidates' matches; a second one also "
                    "reads the log ahead); null: the machine's cores. The outputs do not depend on it; 1 by default "
                    "because tracking, the larger part, stays sequential (benchmarks/loop_search.py)"))


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> PipelineConfig:
    """The defaults, updated by the YAML file at ``path`` (validated: unknown keys / bad types are errors)."""
    data = load_yaml(path) if path is not None else {}
    if overrides:
        data = _deep_update(data, overrides)
    try:
        return from_dict(PipelineConfig, data)
    except RsmError as exc:
        if path is None:
            raise
        raise type(exc)(f"{path}: {exc}") from None


def _deep_update(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _deep_update(out.get(k) or {}, v) if isinstance(v, dict) else v
    return out
