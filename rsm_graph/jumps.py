"""Jumps: short intervals over which two trajectories of the same scans disagree grossly.

A trajectory that follows a wrong alignment shows it as a jump, a step of metres or tens of degrees within
seconds that the other sensors (or a reference) do not have. :func:`jumps` compares the relative motion
of two trajectories over every window of ``window_s`` seconds (or one scan step when the log has no
usable clock) and returns each run of consecutive windows that disagree by more than ``max_xy`` metres or
``max_deg`` degrees as one :class:`Jump`, at the window of the largest disagreement.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import se2


@dataclass(frozen=True)
class Jump:
    start: int            # scan index where the window begins
    end: int              # scan index where it ends
    stamp: float          # stamp of ``end`` (nan without a clock)
    translation_m: float  # |translation| of a(start→end)⁻¹ b(start→end)
    rotation_deg: float


def window_ends(n: int, stamps=None, window_s: float = 5.0) -> np.ndarray:
    """For each scan i, the last scan j > i with stamp_j − stamp_i ≤ ``window_s`` (at least i + 1);
    without stamps, i + 1. The last scan has no window (returned as n − 1, empty)."""
    i = np.arange(n)
    if stamps is None:
        return np.minimum(i + 1, n - 1)
    st = np.asarray(stamps, dtype=float)
    j = np.searchsorted(st, st + window_s, side="right") - 1
    return np.clip(np.maximum(j, i + 1), 0, n - 1)


def window_errors(a, b, stamps=None, window_s: float = 5.0):
    """(i, j, |translation| m, |rotation| deg) of a(i→j)⁻¹ ∘ b(i→j) over every window."""
    a = np.asarray(a, dtype=float).reshape(-1, 3)
    b = np.asarray(b, dtype=float).reshape(-1, 3)
    j = window_ends(len(a), stamps, window_s)
    i = np.arange(len(a))
    keep = j > i
    i, j = i[keep], j[keep]
    err = se2.between(se2.between(a[i], a[j]), se2.between(b[i], b[j]))
    return i, j, np.hypot(err[:, 0], err[:, 1]), np.degrees(np.abs(se2.wrap_angle(err[:, 2])))


def group(i, j, t, r, flagged, stamps=None) -> list[Jump]:
    """One :class:`Jump` per run of consecutive flagged windows (at the window of largest disagreement)."""
    out: list[Jump] = []
    run: list[int] = []
    idx = np.flatnonzero(flagged)
    for n, k in enumerate(idx):
        run.append(k)
        if n + 1 == len(idx) or idx[n + 1] != k + 1:
            worst = max(run, key=lambda q: (r[q] / 10.0 + t[q]))
            stamp = float("nan") if stamps is None else float(np.asarray(stamps)[j[worst]])
            out.append(Jump(int(i[worst]), int(j[worst]), stamp, float(t[worst]), float(r[worst])))
            run = []
    return out


def jumps(a, b, stamps=None, window_s: float = 5.0, max_xy: float = 1.0, max_deg: float = 10.0) -> list[Jump]:
    """Where trajectory ``b`` moves differently from ``a`` (both (N, 3), same scans) by more than
    ``max_xy`` / ``max_deg`` within ``window_s``."""
    i, j, t, r = window_errors(a, b, stamps, window_s)
    return group(i, j, t, r, (t > max_xy) | (r > max_deg), stamps)
