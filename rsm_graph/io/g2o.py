"""2D pose graphs: read g2o, TORO and iSAM files (plain or gzip), write g2o; the graphs are the library's
one pose-graph model, :class:`rsm_graph.graph.PoseGraph`.

Formats (measurement = pose of j in the frame of i, as for GTSAM's ``BetweenFactorPose2(i, j, ...)``):

* g2o: ``VERTEX_SE2 id x y θ``, ``EDGE_SE2 i j dx dy dθ I11 I12 I13 I22 I23 I33`` — upper triangle of the
  information matrix in (x, y, θ) order.
* TORO: ``VERTEX2 id x y θ``, ``EDGE2 i j dx dy dθ I11 I12 I22 I33 I13 I23``.
* iSAM: ``ODOMETRY i j dx dy dθ I11 I12 I13 I22 I23 I33`` (``EDGE2`` is its synonym), g2o order. iSAM's
  own loader reads these six numbers as a square-root information matrix, but the public conversions of
  the same benchmarks (SE-Sync's city10000.g2o, Vertigo's manhattanOlson3500.g2o) and GTSAM's readG2o copy
  them as information; we follow them, so a benchmark graph reads identically from every format.

``EDGE2`` is shared by TORO and iSAM. A file with ODOMETRY lines is iSAM; otherwise the layout of its EDGE2
lines is decided once for the whole file: TORO if every matrix is positive definite in the TORO layout,
else iSAM (g2o order) if every one is positive definite there, else the first bad line is reported.
Edges-only files (no vertices) are allowed; ``FIX`` lines are ignored; landmark and 3D lines are errors.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from ..graph import Edge, PoseGraph
from ._text import open_text, parse_floats


_VERTEX_TAGS = {"VERTEX_SE2": "g2o", "VERTEX2": "toro"}
_EDGE_TAGS = {"EDGE_SE2", "EDGE2", "ODOMETRY"}
_IGNORED_TAGS = {"FIX"}
_LANDMARK_TAGS = {"LANDMARK", "VERTEX_XY", "EDGE_SE2_XY", "POINT2", "EDGE_SE2_POINT_XY"}


def _info_g2o(v) -> np.ndarray:
    a, b, c, d, e, f = v
    return np.array([[a, b, c], [b, d, e], [c, e, f]])


def _info_toro(v) -> np.ndarray:
    i11, i12, i22, i33, i13, i23 = v
    return np.array([[i11, i12, i13], [i12, i22, i23], [i13, i23, i33]])


def _is_pd(m: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(m))) and np.linalg.eigvalsh(m)[0] > 0


def _floats(path, lineno, parts, n, what):
    vals = parse_floats(path, lineno, parts, n, what, finite=False)
    if not np.all(np.isfinite(vals)):
        raise InputError(path, f"{what}: non-finite value", lineno)
    return vals


def _ids(path, lineno, tokens, what):
    try:
        out = [int(t) for t in tokens]
    except ValueError:
        raise InputError(path, f"{what}: vertex id must be an integer, got {' '.join(tokens)!r}", lineno) from None
    if any(i < 0 for i in out):
        raise InputError(path, f"{what}: negative vertex id", lineno)
    return out


def read_graph(path) -> PoseGraph:
    """Read a 2D pose graph in g2o, TORO or iSAM format (gzip-compressed or not)."""
    path = Path(path)
    vertices: dict[int, np.ndarray] = {}
    raw_edges = []   # (lineno, tag, i, j, meas, six info values)
    tags_seen = set()
    with open_text(path) as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            tag = parts[0].upper()
            tags_seen.add(tag)
            if tag in _VERTEX_TAGS:
                if len(parts) < 2:
                    raise InputError(path, f"{tag}: missing vertex id", lineno)
                (vid,) = _ids(path, lineno, parts[1:2], tag)
                vals = _floats(path, lineno, parts[2:], 3, tag)
                if vid in vertices:
                    raise InputError(path, f"{tag}: duplicate vertex id {vid}", lineno)
                vertices[vid] = np.array(vals)
            elif tag in _EDGE_TAGS:
                if len(parts) < 3:
                    raise InputError(path, f"{tag}: missing vertex ids", lineno)
                i, j = _ids(path, lineno, parts[1:3], tag)
                if i == j:
                    raise InputError(path, f"{tag}: edge from vertex {i} to itself", lineno)
                vals = _floats(path, lineno, parts[3:], 9, tag)
                raw_edges.append((lineno, tag, i, j, np.array(vals[:3]), vals[3:]))
            elif tag in _IGNORED_TAGS:
                continue
            elif tag in _LANDMARK_TAGS:
                raise InputError(path, f"{tag}: landmark measurements are not supported (pose graphs only)",
                                 lineno)
            elif tag.startswith(("VERTEX_SE3", "EDGE_SE3", "VERTEX3", "EDGE3")):
                raise InputError(path, f"{tag}: 3D graphs are not supported (2D only)", lineno)
            else:
                raise InputError(path, f"unknown tag {parts[0]!r} (expected VERTEX_SE2/EDGE_SE2, "
                                       "VERTEX2/EDGE2 or ODOMETRY)", lineno)
    if not raw_edges and not vertices:
        raise InputError(path, "no vertices or edges in file")

    edge2_layout = _decide_edge2_layout(path, raw_edges, "ODOMETRY" in tags_seen)
    layouts = {"EDGE_SE2": ("g2o", _info_g2o), "ODOMETRY": ("isam", _info_g2o), "EDGE2": edge2_layout}
    edges = []
    for lineno, tag, i, j, meas, six in raw_edges:
        name, to_info = layouts[tag]
        info = to_info(six)
        if not _is_pd(info):
            raise InputError(path, f"{tag}: information matrix is not positive definite ({name} layout)", lineno)
        if vertices and (i not in vertices or j not in vertices):
            missing = i if i not in vertices else j
            raise InputError(path, f"{tag}: edge refers to vertex {missing}, which the file does not define",
                             lineno)
        edges.append(Edge(i, j, meas, info))

    fmt = _file_format(tags_seen, edge2_layout[0])
    return PoseGraph(nodes=vertices, edges=tuple(edges), fmt=fmt, source=str(path))


def _decide_edge2_layout(path, raw_edges, has_odometry: bool):
    edge2 = [(ln, six) for ln, tag, *_rest, six in raw_edges if tag == "EDGE2"]
    if has_odometry or not edge2:
        return ("isam", _info_g2o)
    if all(_is_pd(_info_toro(six)) for _, six in edge2):
        return ("toro", _info_toro)
    if all(_is_pd(_info_g2o(six)) for _, six in edge2):
        return ("isam", _info_g2o)
    bad = next(ln for ln, six in edge2 if not _is_pd(_info_toro(six)))
    raise InputError(path, "EDGE2: information matrix is not positive definite in the TORO layout "
                           "(I11 I12 I22 I33 I13 I23)", bad)


def _file_format(tags, edge2_name) -> str:
    if "ODOMETRY" in tags:
        return "isam"
    if "EDGE2" in tags:
        return edge2_name
    if "VERTEX2" in tags and "EDGE_SE2" not in tags:
        return "toro"
    return "g2o"


def _fmt(x: float) -> str:
    return repr(float(x))  # shortest text that round-trips exactly


def write_g2o(path, graph: PoseGraph) -> None:
    """Write ``graph`` as g2o (VERTEX_SE2 sorted by id, then EDGE_SE2 in order), atomically."""
    with atomic_write(path, "w", encoding="utf-8") as fh:
        for vid in sorted(graph.vertices):
            x, y, th = graph.vertices[vid]
            fh.write(f"VERTEX_SE2 {vid} {_fmt(x)} {_fmt(y)} {_fmt(th)}\n")
        for e in graph.edges:
            m, I = e.measurement, e.information
            vals = (m[0], m[1], m[2], I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2])
            fh.write(f"EDGE_SE2 {e.i} {e.j} " + " ".join(_fmt(v) for v in vals) + "\n")
