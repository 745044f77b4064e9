"""keyframes_covariance.txt: the marginal covariance of each keyframe pose, one line per keyframe of
keyframes.tum (same stamps, same order).

    # stamp cov_xx cov_xy cov_xt cov_yy cov_yt cov_tt
    1.25 2.1e-05 -3.0e-07 1.1e-07 1.8e-05 2.0e-07 4.4e-07

The six numbers are the upper triangle of the symmetric 3x3 covariance of (x, y, θ) in metres and
radians, along the *world* axes (the frame of keyframes.tum; first order: see
:mod:`rsm_graph.backend.marginals`), relative to the first keyframe, which fixes the gauge (its
covariance is ~0). Numbers use Python's shortest round-trip repr.
"""
from __future__ import annotations

import os

import numpy as np

from ..atomic import atomic_write
from ..errors import InputError
from ._text import data_lines, parse_floats

HEADER = "# stamp cov_xx cov_xy cov_xt cov_yy cov_yt cov_tt  (world axes, m and rad, relative to the first keyframe)"
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def write_covariances(path: str | os.PathLike, stamps, covariances) -> None:
    """Write (N,) stamps and (N, 3, 3) covariances atomically."""
    stamps = np.asarray(stamps, dtype=float).reshape(-1)
    cov = np.asarray(covariances, dtype=float)
    if cov.shape != (len(stamps), 3, 3) or not (np.all(np.isfinite(cov)) and np.all(np.isfinite(stamps))):
        raise ValueError(f"write_covariances: need finite stamps (N,) and covariances (N, 3, 3), got "
                         f"{stamps.shape} and {cov.shape}")
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(HEADER + "\n")
        for t, c in zip(stamps.tolist(), cov):
            fh.write(" ".join(repr(float(v)) for v in (t, *(c[a, b] for a, b in _UPPER))) + "\n")


def read_covariances(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read keyframes_covariance.txt → (stamps (N,), covariances (N, 3, 3)); a malformed line or a
    matrix that is not a covariance (a negative variance) raises :class:`InputError` naming the line."""
    stamps, covs = [], []
    for lineno, fields in data_lines(path):
        t, *upper = parse_floats(path, lineno, fields, 7, "covariance (stamp and 6 upper-triangle entries)")
        c = np.zeros((3, 3))
        for (a, b), v in zip(_UPPER, upper):
            c[a, b] = c[b, a] = v
        if np.any(np.diag(c) < 0):
            raise InputError(path, "negative variance", line=lineno)
        stamps.append(t)
        covs.append(c)
    return np.asarray(stamps, dtype=float), np.asarray(covs, dtype=float).reshape(-1, 3, 3)
