"""Loop-candidate matching side by side: this process and ``workers − 1`` helper processes.

A search's candidates are independent matches (each against the current estimate), so they can run at
once. A job carries everything its match depends on: the merged points of the old place (or nothing, when
the worker chosen already prepared that target), the new keyframe's local map, the prediction, the
matcher's settings. Each worker prepares a target once per estimate (an *epoch*: the loop closer starts
a new one when an optimisation moves the keyframes) and keeps it with the grids of its searches, so the
next search at the same place reuses them. Results go back to the loop closer, which judges them in
candidate order exactly as it judges matches made in-process: the output does not depend on the number
of workers. After the last scan the same helpers take part of the map's persistence labels (:meth:`MatchPool.calls`).
"""
from __future__ import annotations

import multiprocessing
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

_KEPT = 64  # prepared targets a worker keeps (oldest dropped first)


@dataclass(frozen=True)
class MatchJob:
    token: tuple  # (epoch, keyframe range start, end, frame): names the target
    points: np.ndarray | None  # the target's merged points; None: the worker has it already
    source: np.ndarray
    predicted: np.ndarray
    matcher: object  # MatchConfig
    initial_search: str
    min_points: int


class TargetCache:
    """Prepared targets by token, for the current epoch only, the last ``_KEPT`` used. The pool keeps a
    mirror of each helper's cache (same tokens, same order of use), so it knows what a helper holds."""

    def __init__(self):
        self._items: OrderedDict = OrderedDict()
        self._epoch = None

    def has(self, token) -> bool:
        return token[0] == self._epoch and token in self._items

    def get(self, token, make):
        """The item for ``token``, made by ``make()`` if not held."""
        if token[0] != self._epoch:
            self._items.clear()
            self._epoch = token[0]
        if token not in self._items:
            self._items[token] = make()
            while len(self._items) > _KEPT:
                self._items.popitem(last=False)
        self._items.move_to_end(token)
        return self._items[token]

    def run(self, job: MatchJob):
        """The MatchResult of the job, or None when its target has too few points."""
        from ..frontend.correspondences import prepare_target
        from ..frontend.matcher import match_scans

        def make():
            return prepare_target(job.points, job.matcher) if len(job.points) >= job.min_points else None

        target = self.get(job.token, make)
        if target is None:
            return None
        return match_scans(job.source, target, initial_guess=job.predicted, config=job.matcher,
                           initial_search=job.initial_search)


def _serve(conn) -> None:
    from .. import workers

    workers._ignore_interrupt()
    cache = TargetCache()
    while True:
        job = conn.recv()
        if job is None:
            return
        try:
            conn.send((True, job[0](*job[1]) if isinstance(job, tuple) else cache.run(job)))
        except Exception as exc:  # returned to the loop closer, raised there
            conn.send((False, exc))


class MatchPool:
    """Runs MatchJobs here and in ``workers − 1`` helper processes (started on first use)."""

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))
        self.local = TargetCache()
        self._conns: list = []
        self._procs: list = []
        self._held: list[TargetCache] = []  # mirrors of the helpers' caches

    def _start(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        for _ in range(self.workers - 1):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(child,), daemon=True)
            p.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(p)
            self._held.append(TargetCache())

    def run(self, jobs: list, points_of):
        """Results of ``jobs`` (MatchJobs without points), yielded in order; ``points_of(token)`` gives a
        target's points when the worker a job goes to does not hold it. With one worker each job runs when
        its result is asked for (a caller that stops early runs no more); with more, a batch of up to
        ``workers`` jobs runs at once."""
        if self.workers == 1 or len(jobs) == 1:
            for job in jobs:
                yield self._here(job, points_of)
            return
        if not self._procs:
            self._start()
        for first in range(0, len(jobs), self.workers):
            batch = list(enumerate(jobs))[first:first + self.workers]
            slots = self._assign([j.token for _, j in batch])
            sent = []
            for (n, job), slot in zip(batch, slots):
                if slot > 0:
                    held = self._held[slot - 1]
                    pts = None if held.has(job.token) else points_of(job.token)
                    held.get(job.token, lambda: True)
                    self._conns[slot - 1].send(_with_points(job, pts))
                    sent.append((n, slot))
            out = {}
            for (n, job), slot in zip(batch, slots):
                if slot == 0:
                    out[n] = self._here(job, points_of)
            failed = None
            for n, slot in sent:  # every reply is read, so the pipes stay in step after an error
                ok, value = self._conns[slot - 1].recv()
                out[n] = value
                if not ok and failed is None:
                    failed = value
            if failed is not None:
                raise failed
            for n, _ in batch:
                yield out[n]

    def calls(self, jobs: list) -> list:
        """Results of ``jobs``, (function, args) pairs of module-level functions, in order: the first runs
        here, the next ones in the helpers (one each), the rest here."""
        if self.workers > 1 and len(jobs) > 1 and not self._procs:
            self._start()
        sent = list(zip(self._conns, jobs[1:]))
        for conn, job in sent:
            conn.send(job)
        out = [fn(*args) for fn, args in [jobs[0], *jobs[1 + len(sent):]]]
        replies = [conn.recv() for conn, _ in sent]   # every reply is read, so the pipes stay in step
        for ok, value in replies:
            if not ok:
                raise value
        return out[:1] + [value for _, value in replies] + out[1:]

    def _here(self, job, points_of):
        pts = None if self.local.has(job.token) else points_of(job.token)
        return self.local.run(_with_points(job, pts))

    def _assign(self, tokens) -> list[int]:
        """A distinct worker slot per token (0 = this process): one that holds the target if free."""
        free = list(range(len(tokens)))
        slots = [-1] * len(tokens)
        for n, tok in enumerate(tokens):
            have = [s for s in free if (self.local if s == 0 else self._held[s - 1]).has(tok)]
            if have:
                slots[n] = have[0]
                free.remove(have[0])
        for n in range(len(tokens)):
            if slots[n] < 0:
                slots[n] = free.pop(0)
        return slots

    def close(self) -> None:
        for c in self._conns:
            try:
                c.send(None)
            except OSError:
                pass
        for p in self._procs:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        self._conns, self._procs, self._held = [], [], []


def _with_points(job: MatchJob, points) -> MatchJob:
    return MatchJob(job.token, points, job.source, job.predicted, job.matcher, job.initial_search, job.min_points)
