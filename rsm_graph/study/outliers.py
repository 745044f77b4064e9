"""Wrong loop closures, after Sünderhauf & Protzel 2012 ("Switchable constraints for robust pose graph SLAM").

Four protocols choose the endpoints; every wrong edge gets a measurement dx, dy ~ N(0, 0.3 m),
dθ ~ N(0, 10°) and the information of the graph's real loop closures (the real loop closure whose
information has the median log-determinant, so a graph with one kind of loop closure keeps exactly that):

* ``random``: both endpoints uniform over all poses;
* ``local``: the second endpoint within ``window`` poses after the first;
* ``random-group`` / ``local-group``: groups of ``group_size`` consecutive edges (i+m, j+m), m = 0..k−1,
  sharing one measurement, so they agree with each other along straight stretches of the trajectory —
  mutually consistent outliers, the hard case for kernels that judge each edge alone.

A fifth protocol models perceptual aliasing, the way real place recognition goes wrong:

* ``aliasing``: groups of ``group_size`` edges (a + m·s, b + m·s), m = 0..k−1, spread every s =
  ``spacing`` poses over two stretches that are at least ``window`` poses apart, claiming that stretch b
  lies on top of stretch a up to one small wrong rigid offset Δ (dx, dy ~ N(0, 0.3 m), dθ ~ N(0, 10°)):
  z_m = D(a+m·s)⁻¹ ∘ D(a) ∘ Δ ∘ D(b)⁻¹ ∘ D(b+m·s), with D the graph's dead reckoning, plus Gaussian
  noise drawn from the loop-closure information. A group is therefore consistent with itself and with
  the odometry between its edges (a cycle-consistency screen passes it); only the rest of the graph
  can tell it is wrong.

Counts are numbers of wrong *edges* (a group mode with count 200 and group size 10 adds 20 groups);
a percentage is relative to the number of real loop closures. Endpoints never form an odometry pair
(|i − j| = 1) or a self-loop. Everything is drawn from one seeded ``numpy`` generator, so the same
(graph, specs, seed) always gives the same edges.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import se2
from ..errors import UsageError
from ..graph import Edge, PoseGraph as PoseGraph2D

MODES = ("random", "local", "random-group", "local-group", "aliasing")
SIGMA_XY = 0.3
SIGMA_THETA = math.radians(10.0)


@dataclass(frozen=True)
class OutlierSpec:
    mode: str = field(default="random", metadata=dict(help="random | local | random-group | local-group | "
                                                           "aliasing"))
    count: int | None = field(default=None, metadata=dict(min=0, help="number of wrong edges"))
    percent: float | None = field(default=None, metadata=dict(min=0, help="wrong edges as % of real loop closures"))
    group_size: int = field(default=10, metadata=dict(min=1, help="edges per group (group modes)"))
    window: int = field(default=50, metadata=dict(min=2, help="max |i − j| for local modes (poses); min "
                                                              "|a − b| for aliasing"))
    spacing: int = field(default=5, metadata=dict(min=1, help="poses between the edges of an aliasing group"))

    def __post_init__(self):
        if self.mode not in MODES:
            raise UsageError(f"unknown outlier mode {self.mode!r}; valid modes: {', '.join(MODES)}")
        if self.spacing < 1:
            raise UsageError("aliasing spacing must be >= 1")
        if (self.count is None) == (self.percent is None):
            raise UsageError("give exactly one of an outlier count or an outlier percentage")

    def n_edges(self, n_loop_closures: int) -> int:
        if self.count is not None:
            return int(self.count)
        return int(round(self.percent / 100.0 * n_loop_closures))


@dataclass(frozen=True)
class Corrupted:
    graph: PoseGraph2D       # the original edges first, then the wrong ones
    is_outlier: np.ndarray   # (E,) bool over graph.edges
    n_original: int


def parse_specs(text: str, group_size: int = 10, window: int = 50, spacing: int = 5) -> list[OutlierSpec]:
    """``"random:1000,local-group:200"`` (counts) or ``"random:5%"`` → specs."""
    specs = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        mode, sep, amount = item.partition(":")
        if not sep:
            raise UsageError(f"outlier mix item {item!r}: expected MODE:COUNT or MODE:PERCENT%")
        try:
            if amount.endswith("%"):
                specs.append(OutlierSpec(mode, percent=float(amount[:-1]), group_size=group_size, window=window,
                                         spacing=spacing))
            else:
                specs.append(OutlierSpec(mode, count=int(amount), group_size=group_size, window=window,
                                         spacing=spacing))
        except ValueError as exc:
            raise UsageError(f"outlier mix item {item!r}: {exc}") from None
    return specs


def representative_information(graph: PoseGraph2D) -> np.ndarray:
    """Information of the real loop closure with the median log-det (odometry if the graph has none)."""
    odo = graph.odometry_mask()
    pool = [e.information for e, o in zip(graph.edges, odo) if not o] or [e.information for e in graph.edges]
    logdet = np.array([np.linalg.slogdet(m)[1] for m in pool])
    return np.array(pool[int(np.argsort(logdet, kind="stable")[len(pool) // 2])])


def _endpoints(rng, ids: np.ndarray, spec: OutlierSpec, k: int) -> tuple[int, int] | None:
    """Start pair (i, j) of a group of k edges with all pairs (i+m, j+m) valid, or None if impossible."""
    n = len(ids)
    span = k - 1
    if n - span < 2:
        return None
    for _ in range(1000):
        a = int(rng.integers(0, n - span))
        if spec.mode.startswith("local"):
            b = a + int(rng.integers(2, spec.window + 1))
        else:
            b = int(rng.integers(0, n - span))
        if b > n - 1 - span or abs(a - b) < 2 or b < 0:
            continue
        return int(ids[a]), int(ids[b])
    return None


def _aliasing_start(rng, n: int, spec: OutlierSpec, k: int) -> tuple[int, int] | None:
    """Positions (a, b) of the first edge of an aliasing group of k edges, |a − b| >= window."""
    span = (k - 1) * spec.spacing
    if n - span < 1:
        return None
    for _ in range(1000):
        a, b = (int(v) for v in rng.integers(0, n - span, size=2))
        if abs(a - b) >= max(spec.window, span + 2):
            return a, b
    return None


def _aliasing_group(rng, ids, dead, spec: OutlierSpec, k: int, cov_chol) -> list[Edge] | None:
    start = _aliasing_start(rng, len(ids), spec, k)
    if start is None:
        return None
    a, b = start
    delta = np.array([rng.normal(0, SIGMA_XY), rng.normal(0, SIGMA_XY), rng.normal(0, SIGMA_THETA)])
    wrong = se2.compose(se2.compose(dead[a], delta), se2.inverse(dead[b]))  # world offset of stretch b
    edges = []
    for m in range(k):
        pa, pb = a + m * spec.spacing, b + m * spec.spacing
        z = se2.between(dead[pa], se2.compose(wrong, dead[pb]))
        z = se2.compose(z, cov_chol @ rng.normal(0, 1, 3))
        edges.append((int(ids[pa]), int(ids[pb]), z))
    return edges


def inject(graph: PoseGraph2D, specs, seed: int = 0) -> Corrupted:
    """The graph with the wrong loop closures of ``specs`` appended (seeded, reproducible)."""
    rng = np.random.default_rng(seed)
    ids = np.array(graph.node_ids())
    n_lc = int((~graph.odometry_mask()).sum())
    info = representative_information(graph)
    new = []
    dead = None
    for spec in specs:
        total = spec.n_edges(n_lc)
        size = spec.group_size if spec.mode.endswith("group") or spec.mode == "aliasing" else 1
        while total > 0:
            k = min(size, total)
            if spec.mode == "aliasing":
                if dead is None:
                    from .init import spanning_tree_poses

                    dead = spanning_tree_poses(graph)[1]
                    chol = np.linalg.cholesky(np.linalg.inv(info))
                group = _aliasing_group(rng, ids, dead, spec, k, chol)
                if group is None:
                    raise ValueError(f"graph with {len(ids)} poses is too small for aliasing groups of {k} "
                                     f"edges every {spec.spacing} poses, {spec.window} poses apart")
                new.extend(Edge(i, j, z, info.copy()) for i, j, z in group)
                total -= k
                continue
            start = _endpoints(rng, ids, spec, k)
            if start is None:
                raise UsageError(f"graph with {len(ids)} poses is too small for {spec.mode} outliers "
                                 f"(group size {k})")
            z = np.array([rng.normal(0, SIGMA_XY), rng.normal(0, SIGMA_XY), rng.normal(0, SIGMA_THETA)])
            # step along the sorted id list; ids differ at least as much as positions, so no pair is odometry
            a, b = np.searchsorted(ids, start)
            for m in range(k):
                new.append(Edge(int(ids[a + m]), int(ids[b + m]), z.copy(), info.copy()))
            total -= k
    edges = tuple(graph.edges) + tuple(new)
    mask = np.zeros(len(edges), dtype=bool)
    mask[len(graph.edges):] = True
    out = PoseGraph2D(nodes=graph.vertices, edges=edges, fmt=graph.fmt, source=graph.source)
    return Corrupted(graph=out, is_outlier=mask, n_original=len(graph.edges))
