"""The loop closer of a run: candidate search, verification, retries and re-optimisation while the scans
come in; after the last one, the two removal passes around the final optimisation.

The decision rules (candidates, the χ² gate, the search extent) are in :mod:`.loop_closure`; this module
keeps the state between searches. It works on the tracker's keyframes through a small view
(:class:`KeyframeView`: current poses, path length, and a function returning merged local maps), so the
back end does not depend on how the tracker stores them.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .. import se2
from . import loop_closure
from .consistency import chain_poses, conflicting_loops, torn_intervals
from ..graph import PoseGraph
from ..stopwatch import Stopwatch, now
from .graph import whitened_chi2
from .incremental import IncrementalSolver
from .loop_workers import MatchJob, MatchPool
from .optimize import BackendConfig, BackendError, OptimizeResult, optimize


class KeyframeView(Protocol):
    poses: list  # current keyframe estimates (x, y, θ)
    travelled: list  # path length at each keyframe

    def local_map(self, indices, frame: int) -> np.ndarray: ...


@dataclass
class LoopStats:
    tried: int = 0
    accepted: int = 0
    rejected: dict = field(default_factory=dict)  # reason code → count
    optimizations: int = 0  # intermediate re-optimisations
    inlier_ratios: list = field(default_factory=list)
    condition_numbers: list = field(default_factory=list)
    #: every verification: (old keyframe, new keyframe, inlier ratio, gate χ² (NaN if not reached), code)
    attempts: list = field(default_factory=list)
    clock: Stopwatch = field(default_factory=Stopwatch)  # stage optimization: the re-optimisations


@dataclass(frozen=True)
class Solution:
    """The final optimisation: keyframe poses, the optimiser's result and what the removal passes removed.
    When the optimiser fails, ``fallback`` says why and ``poses`` are the front-end estimate (``result``
    is then the first optimum if only the re-optimisation after the removal failed, else None)."""
    poses: np.ndarray
    result: OptimizeResult | None
    fallback: str | None
    removed_conflicting: int
    removed_after_optimization: int


class LoopCloser:
    """Loop closures into ``graph``. ``matcher`` is the sequential MatchConfig (its search window is replaced
    by the loop closure's), ``degenerate_sigma`` the edge policy's (None: degenerate loop matches are
    rejected), ``source_keyframes`` how many keyframes the new keyframe's local map holds, ``workers`` how many
    processes match a search's candidates side by side (:mod:`.loop_workers`; :meth:`close` ends them)."""

    def __init__(self, graph: PoseGraph, config: loop_closure.LoopClosureConfig, matcher, backend: BackendConfig,
                 degenerate_sigma: float | None, min_points: int, source_keyframes: int, workers: int = 1):
        self.graph, self.cfg, self.backend = graph, config, backend
        self.degenerate_sigma, self.min_points, self.source_keyframes = degenerate_sigma, min_points, source_keyframes
        self.matcher = dataclasses.replace(matcher, search_window_xy=config.search_window_xy, search_window_theta=float(
            np.radians(config.search_window_theta)), search_resolution=config.search_resolution,
            search_method=config.search)
        self.stats = LoopStats()
        self.loops: list[tuple[int, int]] = []  # (old, new) keyframes of accepted loop closures
        self.last_loop_kf = -(10 ** 9)  # newest keyframe with an accepted loop closure
        self._since_opt = 0
        self._epoch = 0  # estimate the loop targets are built on; advanced by every re-optimisation
        self.pool = MatchPool(workers)
        #: old keyframe → path length when its verification failed (skipped for ``retry_after`` metres)
        self.set_aside: dict[int, float] = {}
        self._incremental = IncrementalSolver(backend) if config.reoptimizer == "isam2" else None

    def close(self) -> None:
        self.pool.close()

    def due(self, keyframe: int) -> bool:
        return self.cfg.enabled and keyframe % self.cfg.every == 0

    def search(self, i: int, kfs: KeyframeView) -> np.ndarray | None:
        """Look for loop closures of new keyframe ``i``; the re-optimised keyframe poses if the graph was
        re-optimised (a loop that moves it, or ``optimize_every`` accepted loops), else None."""
        lc = self.cfg
        poses = np.array(kfs.poses)
        travelled = np.array(kfs.travelled)
        anchor = travelled[self.last_loop_kf] if self.last_loop_kf >= 0 else 0.0
        radius, window = loop_closure.search_extent(travelled[i] - anchor, lc)
        here = travelled[i]
        self.set_aside = {j: at for j, at in self.set_aside.items() if here - at < lc.retry_after}
        cands = loop_closure.candidates(i, poses, travelled, lc, spacing=max(1, lc.submap_keyframes),
                                        radius=radius, set_aside=self.set_aside)
        if not cands:
            return None
        source = kfs.local_map(range(max(0, i - self.source_keyframes + 1), i + 1), i)
        if len(source) < self.min_points:
            return None
        correcting = False
        # right after an accepted loop closure the estimate here is already corrected: a local match
        # (searching only if it looks bad) suffices, and one loop closure per search keeps it anchored
        tracking = i - self.last_loop_kf <= 2 * lc.every
        matcher = self.matcher if window <= lc.search_window_xy else \
            dataclasses.replace(self.matcher, search_window_xy=window)
        n = lc.submap_keyframes
        jobs = [MatchJob((self._epoch, max(0, j - n), min(i, j + n + 1), j), None, source,
                         se2.between(poses[j], poses[i]), matcher, "auto" if tracking else "always", self.min_points)
                for j in cands]
        matches = self.pool.run(jobs, lambda token: kfs.local_map(range(token[1], token[2]), token[3]))
        for j, job, match in zip(cands, jobs, matches):
            if match is None:  # too few points around j
                continue
            predicted = job.predicted
            measured = self._verify(match, predicted, travelled[i] - travelled[j], (j, i))
            if measured is None:
                self.set_aside[j] = float(travelled[i])
                continue
            self.graph.add_edge(j, i, *measured, "loop")
            self.loops.append((j, i))
            self.last_loop_kf = i
            self._since_opt += 1
            # a loop that disagrees clearly with the estimate will move the graph: re-optimise now so that
            # the next candidates are searched (locally, when tracking) around the corrected estimate
            d = se2.between(predicted, measured[0])
            correcting |= bool(np.hypot(d[0], d[1]) > lc.reoptimize_xy or abs(np.degrees(d[2])) > lc.reoptimize_deg)
            if tracking:
                break
        if correcting or self._since_opt >= lc.optimize_every:
            return self._reoptimize()
        return None

    def _verify(self, match, predicted, path_length: float, pair=(-1, -1)):
        """Verify one candidate's match: (j_T_i, covariance) when accepted, else None (counted, and its attempt
        recorded under ``pair``)."""
        self.stats.tried += 1
        self.stats.inlier_ratios.append(float(match.inlier_ratio))
        self.stats.condition_numbers.append(float(match.condition_number))
        verdict = loop_closure.verify(match, predicted, path_length, self.cfg, self.degenerate_sigma)
        self.stats.attempts.append((*pair, float(match.inlier_ratio), float(verdict.chi2), verdict.code))
        if not verdict.accepted:
            self.stats.rejected[verdict.code] = self.stats.rejected.get(verdict.code, 0) + 1
            return None
        self.stats.accepted += 1
        return match.pose, verdict.covariance

    def _reoptimize(self) -> np.ndarray | None:
        t0 = now()
        try:
            keys, poses = self._solve_now()
        except BackendError:
            self._incremental = None  # its state is undefined after a failure: batch solves from here on
            return None  # keep the front-end estimate; the final optimisation reports the problem
        for k, p in zip(keys, poses):
            self.graph.nodes[k] = p
        self._since_opt = 0
        self._epoch += 1  # the old places' local maps move with the keyframes
        self.stats.optimizations += 1
        self.stats.clock.add("optimization", t0)
        return poses

    def _solve_now(self):
        """(keys, poses) of the whole graph now: incrementally (iSAM2) or by a batch LM solve."""
        if self._incremental is not None:
            return self._incremental.update(self.graph)
        res = optimize(self.graph, dataclasses.replace(self.backend, optimizer="lm"))
        return res.keys, res.poses

    # -- after the last scan ------------------------------------------------------------------------
    def solve(self, travelled) -> Solution:
        """Remove contradicting loop pairs, optimise, drop loops the optimum rejects and re-optimise."""
        conflicting = self.remove_conflicting(travelled)
        removed, res = 0, None
        try:
            res = optimize(self.graph, self.backend)
            removed = self.remove_inconsistent(res)
            if removed:
                # from the optimum just found, where the removed loop closures had little weight left: the
                # graduated steps (needed from the front-end estimate) would only wander off and back
                res = optimize(self.graph, dataclasses.replace(self.backend, graduated=False), res.poses)
        except BackendError as exc:
            if not self.backend.fallback_to_initial:
                raise
            poses = np.array([self.graph.nodes[k] for k in sorted(self.graph.nodes)])
            return Solution(poses, res, f"{exc}; kept the front-end estimate", conflicting, removed)
        return Solution(res.poses, res, None, conflicting, removed)

    def remove_conflicting(self, travelled) -> int:
        """Remove loop closures that contradict another one nearby (:mod:`.consistency`) → how many."""
        if self.cfg.conflict_path <= 0:
            return 0
        g = self.graph
        bad = conflicting_loops(g, chain_poses(g, len(g.nodes)), np.asarray(travelled), self.cfg)
        g.edges = [e for n, e in enumerate(g.edges) if n not in bad]
        return len(bad)

    def remove_inconsistent(self, res: OptimizeResult) -> int:
        """Drop loop edges that still disagree with the optimum ``res`` beyond the χ² gate, or that GNC
        weighted as outliers (a posteriori check) → how many."""
        thr = loop_closure.gate_threshold(self.cfg)
        index = {k: n for n, k in enumerate(res.keys)}
        keep, removed = [], 0
        for n, e in enumerate(self.graph.edges):
            bad = e.kind == "loop" and whitened_chi2(e, res.poses[index[e.i]], res.poses[index[e.j]]) > thr
            if res.edge_weights is not None and e.kind == "loop":
                bad = bad or res.edge_weights[n] < 0.5
            if bad:
                removed += 1
            else:
                keep.append(e)
        self.graph.edges = keep
        return removed

    def kept(self) -> tuple:
        """(old, new) keyframes of the loop closures left in the graph."""
        return tuple((e.i, e.j) for e in self.graph.edges if e.kind == "loop")

    def torn(self, poses) -> list:
        """Keyframe intervals the optimum ``poses`` tears apart (:func:`.consistency.torn_intervals`)."""
        return torn_intervals(self.graph, sorted(self.graph.nodes), poses, loop_closure.gate_threshold(self.cfg))
