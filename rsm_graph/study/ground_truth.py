"""Ground-truth poses for a pose graph, keyed by vertex id.

Accepted files: a g2o / TORO graph (its VERTEX lines; a graph without vertices, such as iSAM's noise-free
``groundtruth/`` constraints, is composed along its odometry instead), a TUM trajectory whose stamps are
the vertex ids, or a plain table of ``x y theta`` rows, one per vertex id 0, 1, 2, … (Vertigo's
``*_nodes_groundTruth.dat``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError, RsmError
from ..io._text import open_text


def _first_data_line(path) -> list[str]:
    with open_text(path) as fh:
        for line in fh:
            parts = line.split()
            if parts and not parts[0].startswith("#"):
                return parts
    raise InputError(path, "empty ground-truth file")


def read_ground_truth(path) -> dict[int, np.ndarray]:
    path = Path(path)
    first = _first_data_line(path)
    if first[0][0].isalpha():
        from ..io.g2o import read_graph
        from .init import spanning_tree_poses

        graph = read_graph(path)
        if graph.vertices:
            return dict(graph.vertices)
        ids, poses = spanning_tree_poses(graph)
        return dict(zip(ids, poses))
    if len(first) == 8:
        from ..io.tum import read_tum

        stamps, poses = read_tum(path)
        ids = np.rint(stamps).astype(np.int64)
        bad = np.nonzero(np.abs(stamps - ids) > 1e-6)[0]
        if len(bad):
            raise InputError(path, f"TUM ground truth needs vertex ids as stamps; got stamp {stamps[bad[0]]!r}")
        return dict(zip(ids.tolist(), poses))
    if len(first) == 3:
        from ..io._text import parse_floats

        rows = []
        with open_text(path) as fh:
            for lineno, line in enumerate(fh, 1):
                parts = line.split()
                if parts and not parts[0].startswith("#"):
                    rows.append(parse_floats(path, lineno, parts, 3, "ground-truth node (x y theta)"))
        return {k: np.array(r) for k, r in enumerate(rows)}
    raise InputError(path, f"unrecognised ground truth: expected a g2o/TORO graph, a TUM file (8 columns) or "
                           f"'x y theta' rows; the first line has {len(first)} columns", 1)


def common(ids, poses, truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``poses`` and of the truth for the ids present in both."""
    keep = [k for k, v in enumerate(ids) if v in truth]
    if len(keep) < 2:
        raise RsmError(f"only {len(keep)} of the graph's {len(ids)} vertex ids have a ground-truth pose")
    return poses[keep], np.array([truth[ids[k]] for k in keep])


def remap_ids(truth: dict, stride: int = 1, offset: int = 0) -> dict:
    """The truth with its vertex k renamed offset + stride·k (e.g. a GPS truth for every tenth pose)."""
    if stride < 1 or offset < 0:
        raise RsmError(f"ground-truth id mapping needs stride >= 1 and offset >= 0, got {stride}, {offset}")
    return {offset + stride * int(k): v for k, v in truth.items()}
