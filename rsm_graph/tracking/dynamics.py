"""Moving objects in the pipeline: the temporal persistence test run on the tracked scans.

Two uses of :class:`~rsm_graph.frontend.persistence.PersistenceFilter` (its evidence model: a return
re-observed by an earlier scan is evidence for "static", a return inside space an earlier beam saw through
is evidence for "dynamic"; the decision is the Bernoulli log-likelihood ratio against ``tau``):

* :class:`OnlinePrior` (``dynamics.prior_weights``): while tracking, each scan's preprocessed points are
  tested against the last L tracked scans, placed by the motion guess, and the posterior P(static) is
  handed to ``match_scans`` as ``prior_weights``.
* :func:`label_scans` (``dynamics.labels``): after the final optimisation, every valid beam of every scan
  is tested against the ``window`` scans before it and after it, ``stride`` scans apart, placed by the
  final poses. A beam is *dynamic* when its LLR is below ``tau``: the same rule as the prior weight
  below 0.5 that marks ``MatchResult.dynamic`` (with the default ``tau = 0``). Comparing scans ``stride``
  apart lets a walking person move beyond ``radius`` between the two views; looking both ways gives a
  return seen only once (a person met at a corner) evidence from the scans that follow.

The labels drive the map (dynamic returns mark no cell occupied, their rays still clear free space) and
are written per beam to ``labels.npz`` (:mod:`rsm_graph.io.labels`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se2


@dataclass(frozen=True)
class DynamicsConfig:
    labels: bool = field(default=False, metadata=dict(
        help="label every valid beam static / dynamic by temporal persistence against the neighbouring scans "
             "(final poses; matcher.persistence.* sets the test): labels.npz and counts in report.json. Off by "
             "default: it costs about as much time as the rest of the run (benchmarks/dynamic.py)"))
    window: int = field(default=10, metadata=dict(
        min=1, max=100, help="the labels compare a scan with this many scans on each side"))
    stride: int = field(default=5, metadata=dict(
        min=1, max=100, help="... those ``stride`` apart: scans k ± stride, k ± 2·stride, …"))
    prior_weights: bool = field(default=False, metadata=dict(
        help="while tracking, weight each scan's points in the match by their persistence P(static) "
             "against the last matcher.persistence.window tracked scans"))
    static_map: bool = field(default=True, metadata=dict(
        help="build map.pgm (and trajectory.png's map) from the static returns: the keyframes' returns labelled "
             "dynamic by the same test mark nothing occupied, their rays still clear free space (false: every "
             "return, movers leave trails)"))
    clear_views: int = field(default=2, metadata=dict(
        min=0, max=1000, help="the map's change rule: a cell whose last static hit is followed by this many keyframes "
                              "whose rays pass clearly through it (more than dynamics.clear_sigmas residual sigmas "
                              "plus a cell diagonal from the surface they end on) is free, however long a body "
                              "rested there before (0: accumulated log-odds alone)"))
    clear_sigmas: float = field(default=3.0, metadata=dict(
        min=0.0, max=100.0, help="... the margin in units of matcher.sigma (range noise and relative pose error)"))
    clear_earlier: bool = field(default=False, metadata=dict(
        help="... also free a cell whose first static hit is preceded by that many clear keyframes (a body that "
             "arrived and stayed: the map shows what was always there rather than the latest state)"))


class OnlinePrior:
    """The persistence filter fed with the tracked scans; ``weights`` gives the prior for a new scan."""

    def __init__(self, match_config, enabled: bool):
        from ..frontend.persistence import PersistenceFilter

        self.enabled = enabled
        self.filter = PersistenceFilter(match_config.persistence) if enabled else None

    def weights(self, points, world_pose) -> np.ndarray | None:
        """P(static) of ``points`` (laser frame) if the scan is at ``world_pose``; None when off or empty."""
        if not self.enabled or len(self.filter) == 0 or len(points) == 0:
            return None
        return self.filter.evaluate(points, world_pose).weights

    def remember(self, points, world_pose) -> None:
        if self.enabled and len(points):
            self.filter.add(points, world_pose)


def label_scans(scans, poses, persistence, window: int = 10, stride: int = 5, only=None,
                calls=None) -> list[np.ndarray]:
    """Per scan, a bool array over its beams: True where the valid beam's return is dynamic.

    ``poses`` (N, 3) are world_T_laser of the scans; ``persistence`` is a PersistenceConfig (the test's
    radius, p_s, p_d, tau, beam tolerance; its own window is not used: ``window`` scans are compared on
    each side). Invalid beams (no return) are False. ``only``: label just these scan indices (the map's
    keyframes), still against all their neighbours; the list then holds one array per index given.

    The evidence is gathered witness by witness: each scan that neighbours some labelled scans testifies
    about all their points in one go (one k-d tree query), and every labelled point adds up its hits and
    misses, integers, whatever the order. ``calls``: runs a list of (function, args) side by side and
    returns their results in order (e.g. :meth:`~rsm_graph.backend.loop_workers.MatchPool.calls`); the
    witnesses are then split between them, with the same labels.
    """
    from ..frontend.persistence import log_likelihood_ratio

    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    scans = list(scans)
    if len(poses) != len(scans):
        raise ValueError(f"label_scans: {len(poses)} poses for {len(scans)} scans")
    n = len(scans)
    todo = list(range(n)) if only is None else [int(k) for k in only]
    needed = sorted({o for k in todo for j in range(-window, window + 1) for o in [k + j * stride] if 0 <= o < n})
    points = {k: np.asarray(scans[k].points(), dtype=float) for k in needed}
    asked = list(_witnesses(todo, points, n, window, stride).items())
    items = [(other, [todo[t] for t in ts]) for other, ts in asked]
    parts = _split(items, points, 1 if calls is None else 2)
    if len(parts) > 1:
        jobs = [(testimonies, ({k: points[k] for o, ks in part for k in (o, *ks)}, poses, part, persistence))
                for part in parts]
        said = [x for res in calls(jobs) for x in res]
    else:
        said = testimonies(points, poses, items, persistence)
    hits = [np.zeros(len(points[k]), dtype=int) for k in todo]
    misses = [np.zeros(len(points[k]), dtype=int) for k in todo]
    for (_, ts), (_, ks), (h, m) in zip(asked, items, said):
        at = np.cumsum([0] + [len(points[k]) for k in ks])
        for t, a, b in zip(ts, at[:-1], at[1:]):
            hits[t] += h[a:b]
            misses[t] += m[a:b]
    out = []
    for t, k in enumerate(todo):
        flags = np.zeros(len(scans[k].ranges), dtype=bool)
        if len(points[k]):
            llr = log_likelihood_ratio(hits[t], misses[t], persistence.p_static, persistence.p_dynamic)
            flags[np.flatnonzero(scans[k].valid)] = llr < persistence.tau
        out.append(flags)
    return out


def _witnesses(todo, points, n, window, stride) -> dict:
    """Witness scan → positions in ``todo`` of the scans it testifies about (those with points)."""
    asked: dict = {}
    for t, k in enumerate(todo):
        if not len(points[k]):
            continue
        for j in range(1, window + 1):
            for other in (k - j * stride, k + j * stride):
                if 0 <= other < n and len(points[other]):
                    asked.setdefault(other, []).append(t)
    return asked


def _split(items, points, parts: int) -> list:
    """``items`` cut into ``parts`` consecutive pieces of about the same number of points asked about."""
    if parts < 2 or len(items) < 2:
        return [items]
    size = np.cumsum([sum(len(points[k]) for k in ks) for _, ks in items])
    cut = int(np.clip(np.searchsorted(size, size[-1] / 2.0), 1, len(items) - 1))
    return [items[:cut], items[cut:]]


def testimonies(points, poses, items, persistence) -> list:
    """Per (witness scan, [scans asked about]) of ``items``, the witness's (hit, miss) booleans over the
    asked scans' points, concatenated in their order; ``points`` maps scan index → laser-frame points,
    ``poses`` are every scan's world_T_laser."""
    from ..frontend.persistence import witness_counts

    out = []
    for other, ks in items:
        per_point = np.repeat(poses[ks], [len(points[k]) for k in ks], axis=0)
        out.append(witness_counts(points[other], poses[other], np.concatenate([points[k] for k in ks]),
                                  per_point, persistence))
    return out


def counts(scans, labels) -> dict:
    """Totals for report.json: scans labelled, valid beams, dynamic beams."""
    return {"scans": len(labels), "valid_beams": int(sum(int(np.count_nonzero(s.valid)) for s in scans)),
            "dynamic_beams": int(sum(int(np.count_nonzero(d)) for d in labels))}
