"""CARMEN logs (``.clf``, ``.log``, plain or gzipped): reader and writer.

Line formats (the counts in a line are followed: ``n`` ranges, then ``n_rem`` remissions)::

    FLASER|RLASER n r1..rn  x y θ  odom_x odom_y odom_θ  ipc_stamp host logger_stamp     (old format)
    ROBOTLASER1|2 type start fov res max_range accuracy rem_mode n r1..rn n_rem e1..e_nrem
                  laser_x laser_y laser_θ  x y θ  tv rv fwd_safety side_safety turn_axis  ipc_stamp host logger_stamp
    RAWLASER1..4  type start fov res max_range accuracy rem_mode n r1..rn n_rem e1..e_nrem  ipc_stamp host logger_stamp
    ODOM          x y θ tv rv accel  ipc_stamp host logger_stamp
    PARAM         name value  ipc_stamp host logger_stamp

The scan stamp is the ipc stamp (the one the Freiburg relations and the ROS bags use). Odometry is the
pose stored in the laser line (FLASER odom fields, ROBOTLASER robot pose); RAWLASER lines carry none and
get the ODOM lines interpolated at their stamp. The laser offset comes from the ROBOTLASER poses
(robot⁻¹ ∘ laser), or for FLASER/RLASER from ``PARAM robot_{front,rear}laser_{offset,side_offset,
angular_offset}`` (the rear laser faces backwards: angular offset π unless the log says otherwise).

Old-format lines carry no beam geometry. They are taken to span 180° from −90° with spacing 180°/(n−1)
(the convention of the ROS bags converted from these logs) unless ``beam_spacing_deg`` is given, and no
max range: ``PARAM robot_front_laser_max`` (or ``robot_rear_laser_max``) when present, else 50 m. The
fallback is a choice made from the data: in the Radish/Freiburg logs the scanners' no-return codes are
50.0, 51.05–51.25, 81.87–81.91 m and no genuine reading reaches 50 m, so readings ≥ 50 m mean "no
return". Pass ``range_max=`` to override.
"""
from __future__ import annotations

import gzip
import math
import os
from typing import Iterable, Iterator

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from ._odom import OdomInterpolator
from ._text import open_text, parse_floats
from .scan import Scan, make_scan, with_odom
from .stats import ReadStats

OLD_LASERS = ("FLASER", "RLASER")
ROBOT_LASERS = ("ROBOTLASER1", "ROBOTLASER2")
RAW_LASERS = ("RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4")
LASER_TYPES = OLD_LASERS + ROBOT_LASERS + RAW_LASERS
KEYWORDS = LASER_TYPES + ("ODOM", "PARAM", "SYNC", "TRUEPOS", "NEFF", "LASER3", "LASER4", "ROBOTLASER0")
# When a log holds several laser messages, the front laser is read; ROBOTLASER1 first because it is the
# richest record of it (geometry, max range and both poses), RAWLASER1 last because it has no pose.
_PREFERENCE = ("ROBOTLASER1", "FLASER", "RAWLASER1", "ROBOTLASER2", "RLASER", "RAWLASER2", "RAWLASER3",
               "RAWLASER4")
_PEEK_LINES = 5000
FALLBACK_RANGE_MAX = 50.0
_REAR = {"RLASER", "ROBOTLASER2", "RAWLASER2"}


_COUNT_HINT = "the beam count in the line does not match the readings given (or the line is cut short)"


def _stamp_after(tokens, k, path, lineno, what):
    """The ipc stamp at token k (host and logger stamp after it are optional). Its position follows from
    the counts in the line, so a count that does not match the readings shows up here: said so."""
    if len(tokens) < k + 1:
        raise InputError(path, f"{what}: line ends before the timestamp (expected at least {k + 1} fields, "
                               f"found {len(tokens)}): {_COUNT_HINT}", line=lineno)
    if len(tokens) > k + 3:
        raise InputError(path, f"{what}: {len(tokens) - k - 3} unexpected extra fields after the "
                               f"timestamp, host and logger stamp (the counts in the line do not match the "
                               f"readings given)", line=lineno)
    try:
        float(tokens[k])
    except ValueError:
        raise InputError(path, f"{what}: field {k + 1} ({tokens[k]!r}), where the counts put the timestamp, is "
                               f"not a number: {_COUNT_HINT} ({len(tokens)} fields, expected {k + 3})",
                         line=lineno) from None
    return parse_floats(path, lineno, tokens[k:k + 1], None, f"{what} timestamp")[0]


def _count(tokens, k, path, lineno, what, hint=""):
    if len(tokens) <= k:
        raise InputError(path, f"{what}: line ends before the count field {k}" + (f": {hint}" if hint else ""),
                         line=lineno)
    try:
        n = int(tokens[k])
    except ValueError:
        raise InputError(path, f"{what}: count field {k} ({tokens[k]!r}) is not an integer"
                               + (f": {hint}" if hint else ""), line=lineno) from None
    if n < 0:
        raise InputError(path, f"{what}: negative count {n}", line=lineno)
    return n


_FLASER_POSES = ("laser x", "laser y", "laser theta", "odometry x", "odometry y", "odometry theta")
_ROBOTLASER_POSES = ("laser x", "laser y", "laser theta", "odometry x", "odometry y", "odometry theta", "tv", "rv",
                     "forward safety", "side safety", "turn axis")
_ODOM = ("x", "y", "theta", "tv", "rv", "acceleration")


def _floats(tokens, a, b, path, lineno, what, finite=True, names=()):
    """Fields a..b-1 as floats; ``finite``: NaN/inf are errors (stamps, poses, beam geometry; ranges may
    hold them, as "no return")."""
    if len(tokens) < b:
        raise InputError(path, f"{what}: line has {len(tokens)} fields but its counts need at least {b}",
                         line=lineno)
    try:
        v = np.array(tokens[a:b], dtype=float)
    except ValueError:
        parse_floats(path, lineno, tokens[a:b], None, what, finite=False)  # raises, naming the bad field
        raise
    if finite and not np.all(np.isfinite(v)):
        i = int(np.flatnonzero(~np.isfinite(v))[0])
        name = f"the {names[i]} (field {a + i + 1}" if i < len(names) else f"field {a + i + 1} of the line ("
        raise InputError(path, f"{what}: {name}, {tokens[a + i]!r}) is not a finite number", line=lineno)
    return v


class _Params:
    """The PARAM lines that matter for scans."""

    def __init__(self):
        self.values: dict[str, str] = {}

    def number(self, name, default):
        v = self.values.get(name)
        try:
            return float(v) if v is not None else default
        except ValueError:
            return default

    def offset(self, laser: str):
        side = "rear" if laser in _REAR else "front"
        return (self.number(f"robot_{side}laser_offset", 0.0),
                self.number(f"robot_{side}laser_side_offset", 0.0),
                self.number(f"robot_{side}laser_angular_offset", math.pi if side == "rear" else 0.0))

    def range_max(self, laser: str):
        side = "rear" if laser in _REAR else "front"
        return self.number(f"robot_{side}_laser_max", FALLBACK_RANGE_MAX)


def peek_laser_types(path) -> list[str]:
    """Laser message types present in the first lines of a log (the whole log if those hold none),
    most preferred first."""
    found = _laser_types(path, _PEEK_LINES)
    return found or _laser_types(path, None)


def _laser_types(path, max_lines) -> list[str]:
    seen = set()
    with open_text(path) as lines:
        for i, line in enumerate(lines):
            if max_lines is not None and i >= max_lines:
                break
            word = line.split(" ", 1)[0].strip()
            if word in LASER_TYPES:
                seen.add(word)
    return [t for t in _PREFERENCE if t in seen]


def looks_like_carmen(first_line: str) -> bool:
    word = first_line.split(" ", 1)[0].strip()
    return word.startswith("#") or word in KEYWORDS


def read_carmen(path: str | os.PathLike, scan_topic: str | None = None, skip_bad: bool = False,
                beam_spacing_deg: float | None = None, range_max: float | None = None,
                stats: ReadStats | None = None) -> Iterator[Scan]:
    """Stream the scans of one laser from a CARMEN log (see the module docstring for the rules)."""
    stats = stats if stats is not None else ReadStats()
    stats.format = "carmen"
    laser = _choose_laser(path, scan_topic)
    stats.scan_topic = laser
    params = _Params()
    stats.params = params.values
    interp = OdomInterpolator() if laser in RAW_LASERS else None
    if interp is not None:
        stats.odom_topic = "ODOM"
    elif laser is not None:
        stats.odom_topic = laser
    spacing = None if beam_spacing_deg is None else math.radians(beam_spacing_deg)
    last_odom_t = None
    with open_text(path) as lines:
        for line in lines:
            lineno = lines.lineno
            tokens = line.split()
            if not tokens or tokens[0].startswith("#"):
                continue
            word = tokens[0]
            stats.messages[word] += 1
            try:
                if word == "PARAM":
                    if len(tokens) < 3:
                        raise InputError(path, "PARAM: expected a name and a value", line=lineno)
                    params.values[tokens[1]] = tokens[2]
                elif word == laser:
                    scan = _parse_laser(word, tokens, path, lineno, params, spacing, range_max)
                    if interp is None:
                        stats.n_scans += 1
                        yield scan
                    else:
                        for s, pose in interp.add_scan(scan.stamp, scan):
                            stats.n_scans += 1
                            yield with_odom(s, pose)
                elif word == "ODOM" and interp is not None:
                    t, v = _odom_reading(tokens, path, lineno, last_odom_t)
                    last_odom_t = t
                    stats.n_odom += 1
                    for s, pose in interp.add_odom(t, v[:3]):
                        stats.n_scans += 1
                        yield with_odom(s, pose)
            except InputError as err:
                if not skip_bad:
                    raise
                stats.skip(err)
    if interp is not None:
        for s, pose in interp.finish():
            stats.n_scans += 1
            yield with_odom(s, pose)


def _choose_laser(path, scan_topic: str | None) -> str | None:
    """The laser message to read: the one asked for (validated), else the preferred one the log has."""
    if scan_topic is None:
        found = peek_laser_types(path)
        return found[0] if found else None
    laser = scan_topic.upper()
    if laser not in LASER_TYPES:
        raise InputError(path, f"unknown CARMEN laser message {scan_topic!r}; choose one of "
                               f"{', '.join(LASER_TYPES)}")
    return laser


def _odom_reading(tokens, path, lineno, last_odom_t):
    """(stamp, values) of an ODOM line; stamps must not go backwards, the interpolation relies on it."""
    v = _floats(tokens, 1, 7, path, lineno, "ODOM", names=_ODOM)
    t = _stamp_after(tokens, 7, path, lineno, "ODOM")
    if last_odom_t is not None and t < last_odom_t:
        raise InputError(path, f"ODOM stamp {t!r} is before the previous one ({last_odom_t!r})",
                         line=lineno)
    return t, v


def _parse_laser(word, tokens, path, lineno, params: _Params, spacing, range_max) -> Scan:
    if word in OLD_LASERS:
        n = _count(tokens, 1, path, lineno, word)
        ranges = _floats(tokens, 2, 2 + n, path, lineno, word, finite=False)
        poses = _floats(tokens, 2 + n, 8 + n, path, lineno, f"{word} poses", names=_FLASER_POSES)
        stamp = _stamp_after(tokens, 8 + n, path, lineno, word)
        inc = spacing if spacing is not None else (math.pi / (n - 1) if n > 1 else 0.0)
        rmax = range_max if range_max is not None else params.range_max(word)
        return make_scan(stamp, ranges, -math.pi / 2, inc, 0.0, rmax, odom=poses[3:6],
                         laser_offset=params.offset(word), log_pose=poses[0:3], index=lineno)
    head = _floats(tokens, 2, 7, path, lineno, f"{word} header", finite=False)
    start, _fov, res, max_r, _acc = head
    for i, ok in enumerate((math.isfinite(start), math.isfinite(_fov), math.isfinite(res), not math.isnan(max_r))):
        if not ok:  # the beam geometry; a max range may be +inf (no limit)
            name = ("start angle", "field of view", "angular resolution", "max range")[i]
            raise InputError(path, f"{word}: the {name} (field {3 + i}, {tokens[2 + i]!r}) is not a finite number",
                             line=lineno)
    n = _count(tokens, 8, path, lineno, word)
    ranges = _floats(tokens, 9, 9 + n, path, lineno, word, finite=False)
    n_rem = _count(tokens, 9 + n, path, lineno, f"{word} remission", hint=_COUNT_HINT)
    k = 10 + n
    rem = _floats(tokens, k, k + n_rem, path, lineno, f"{word} remissions", finite=False) if n_rem else None
    if rem is not None and n_rem != n:
        rem = None  # remissions of a different beam count cannot be paired with the ranges
    k += n_rem
    inc = spacing if spacing is not None else res
    rmax = range_max if range_max is not None else max_r
    if word in ROBOT_LASERS:
        poses = _floats(tokens, k, k + 11, path, lineno, f"{word} poses", names=_ROBOTLASER_POSES)
        stamp = _stamp_after(tokens, k + 11, path, lineno, word)
        from ..se2 import between

        offset = between(poses[3:6], poses[0:3])
        return make_scan(stamp, ranges, start, inc, 0.0, rmax, odom=poses[3:6], laser_offset=offset,
                         intensities=rem, log_pose=poses[0:3], index=lineno)
    stamp = _stamp_after(tokens, k, path, lineno, word)
    return make_scan(stamp, ranges, start, inc, 0.0, rmax, odom=None, laser_offset=params.offset(word),
                     intensities=rem, index=lineno)


# ---------------------------------------------------------------------------------------------- writer

def _fmt(v: float) -> str:
    return repr(float(v))


def _pose_tuple(p):
    from ..se2 import from_pose2

    return tuple(from_pose2(p).tolist())


def carmen_lines(scans: Iterable[Scan], fmt: str = "ROBOTLASER1", host: str = "rsm_graph",
                 range_decimals: int | None = 4, odometry=None) -> Iterator[str]:
    """The lines of a CARMEN log for ``scans`` (see :func:`write_carmen`)."""
    fmt = fmt.upper()
    if fmt not in ("FLASER", "ROBOTLASER1"):
        raise ValueError(f"write_carmen: fmt must be FLASER or ROBOTLASER1, not {fmt!r}")
    yield "# written by rsm_graph"
    yield "# message formats defined: PARAM ODOM FLASER ROBOTLASER1"
    odo = [] if odometry is None else list(zip(np.asarray(odometry[0], float).tolist(),
                                               np.asarray(odometry[1], float).reshape(-1, 3).tolist()))
    oi = 0
    first = True
    rf = "{!r}" if range_decimals is None else f"{{:.{range_decimals}f}}"
    for scan in scans:
        if first:
            first = False
            ox, oy, oth = _pose_tuple(scan.laser_offset)
            for name, value in (("robot_frontlaser_offset", ox), ("robot_frontlaser_side_offset", oy),
                                ("robot_frontlaser_angular_offset", oth),
                                ("robot_front_laser_max", scan.range_max)):
                yield f"PARAM {name} {_fmt(value)} {_fmt(scan.stamp)} {host} {_fmt(scan.stamp)}"
        while oi < len(odo) and odo[oi][0] <= scan.stamp:
            t, (x, y, th) = odo[oi]
            yield f"ODOM {_fmt(x)} {_fmt(y)} {_fmt(th)} 0 0 0 {_fmt(t)} {host} {_fmt(t)}"
            oi += 1
        # readings that are not valid are written as range_max, CARMEN's own "no return" code (0 when
        # there is no finite max range: the reader drops readings <= range_min = 0)
        rmax = scan.range_max
        r = np.where(scan.valid, scan.ranges, rmax if math.isfinite(rmax) else 0.0)
        ranges = " ".join(rf.format(v) for v in r.tolist())
        n = r.shape[0]
        odom = (0.0, 0.0, 0.0) if scan.odom is None else _pose_tuple(scan.odom)
        from ..se2 import compose

        laser = tuple(compose(np.array(odom), np.array(_pose_tuple(scan.laser_offset))).tolist())
        ts = f"{_fmt(scan.stamp)} {host} {_fmt(scan.stamp)}"
        if fmt == "FLASER":
            _check_flaser_geometry(scan)
            yield (f"FLASER {n} {ranges} {' '.join(map(_fmt, laser))} {' '.join(map(_fmt, odom))} {ts}")
        else:
            a = scan.angles
            res = float(a[1] - a[0]) if n > 1 else 0.0
            fov = res * (n - 1)
            yield (f"ROBOTLASER1 0 {_fmt(a[0])} {_fmt(fov)} {_fmt(res)} {_fmt(rmax)} 0.01 0 {n} {ranges} 0 "
                   f"{' '.join(map(_fmt, laser))} {' '.join(map(_fmt, odom))} 0 0 0 0 0 {ts}")
    for t, (x, y, th) in odo[oi:]:
        yield f"ODOM {_fmt(x)} {_fmt(y)} {_fmt(th)} 0 0 0 {_fmt(t)} {host} {_fmt(t)}"


def _check_flaser_geometry(scan: Scan) -> None:
    n = scan.n_beams
    expect = -math.pi / 2 + (math.pi / (n - 1)) * np.arange(n) if n > 1 else np.array([-math.pi / 2])
    if scan.angles.shape != expect.shape or np.max(np.abs(scan.angles - expect)) > 1e-9:
        raise ValueError("write_carmen: FLASER lines can only hold 180° scans from −90° spaced 180°/(n−1); "
                         "use fmt='ROBOTLASER1' for other beam geometries")


def write_carmen(path: str | os.PathLike, scans: Iterable[Scan], fmt: str = "ROBOTLASER1",
                 host: str = "rsm_graph", range_decimals: int | None = 4, odometry=None) -> None:
    """Write scans as a CARMEN log, atomically; gzipped (deterministic bytes: mtime 0, no name) when the
    path ends in ``.gz``.

    ``fmt='ROBOTLASER1'`` (default) keeps any beam geometry and the max range; ``'FLASER'`` is the old
    format (180° from −90°, spacing 180°/(n−1) only). The laser offset and max range of the first scan
    are written as PARAM lines. ``odometry=(stamps, poses (N, 3))`` adds ODOM lines in stamp order.
    Ranges are written with ``range_decimals`` decimals (CARMEN logs use 2–3; None: exactly, as stamps and
    poses are).
    """
    text_lines = carmen_lines(scans, fmt=fmt, host=host, range_decimals=range_decimals, odometry=odometry)
    gz = str(path).endswith(".gz")
    with atomic_write(path, "wb") as raw:
        sink = gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) if gz else raw
        try:
            for line in text_lines:
                sink.write((line + "\n").encode("utf-8"))
        finally:
            if gz:
                sink.close()
