"""labels.npz: per-scan, per-beam dynamic labels of a run (readable with NumPy alone).

Arrays (``np.load("labels.npz")``):

* ``stamps`` (N,) float64 — the scan stamps, in the order of trajectory.tum;
* ``beams`` (N,) int32 — the number of beams of each scan;
* ``offsets`` (N + 1,) int64 and ``dynamic`` (M,) int32 — the indices of scan k's dynamic beams are
  ``dynamic[offsets[k]:offsets[k + 1]]`` (beam 0 is the first beam of the scan as logged).

A beam is dynamic when its return was judged to come from a moving body (see
:mod:`rsm_graph.tracking.dynamics`); beams without a return are never dynamic. To get a dense (N, B) mask::

    f = np.load("labels.npz"); mask = np.zeros((len(f["stamps"]), f["beams"].max()), bool)
    for k in range(len(mask)): mask[k, f["dynamic"][f["offsets"][k]:f["offsets"][k + 1]]] = True
"""
from __future__ import annotations

import io

import numpy as np


def labels_bytes(stamps, labels) -> bytes:
    """The .npz file content for ``labels`` (per scan a bool array over its beams)."""
    idx = [np.flatnonzero(np.asarray(d, bool)).astype(np.int32) for d in labels]
    offsets = np.concatenate([[0], np.cumsum([len(i) for i in idx])]).astype(np.int64)
    buf = io.BytesIO()
    np.savez_compressed(buf, stamps=np.asarray(stamps, dtype=np.float64),
                        beams=np.array([len(d) for d in labels], dtype=np.int32), offsets=offsets,
                        dynamic=np.concatenate(idx) if idx else np.zeros(0, np.int32))
    return buf.getvalue()


def read_labels(path) -> tuple[np.ndarray, list[np.ndarray]]:
    """(stamps, per scan a bool array over its beams) from a labels.npz."""
    from ..errors import InputError

    try:
        with np.load(path) as f:
            stamps, beams, offsets, dyn = f["stamps"], f["beams"], f["offsets"], f["dynamic"]
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(path, f"not a labels.npz file ({exc})") from None
    out = []
    for k, n in enumerate(beams):
        m = np.zeros(int(n), bool)
        m[dyn[offsets[k]:offsets[k + 1]]] = True
        out.append(m)
    return stamps, out
