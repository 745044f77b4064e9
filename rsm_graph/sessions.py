"""Many logs, one run: logs that continue each other become one trajectory; separate sessions are linked.

``rsm-graph run A B C …`` reads every log, orders them by their first scan stamp and groups them:

* **continuation** (one recording split in files): log B continues log A when B starts after A ends, the
  pause between them is no longer than the longest pause between two scans inside A or B (a split loses
  no time the recording did not already lose), and — when both have odometry — B's first odometry pose is
  where A's odometry was heading: the jump from A's last odometry pose, less the motion at A's last
  velocity over the pause, passes the loop-closure χ² gate under the wheel-odometry noise model of that
  motion. A group of continuing logs is one session: their scans are run as one stream.
* **separate sessions** otherwise (odometry restarted, or a pause longer than the recording shows). Each
  is run on its own, then linked to the sessions already linked by the global place search of
  :mod:`rsm_graph.backend.place_search` (no initial guess between them); the linked sessions are
  optimised as one graph and give one map. A session that cannot be linked keeps its own frame and is
  reported, not forced in.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import se2
from .backend import odometry
from .backend.loop_closure import gate_threshold
from .chi2 import mahalanobis2


@dataclass(frozen=True)
class LogSpan:
    """One log as read: its path, scans and what the continuation test looks at."""
    path: Path
    scans: tuple
    max_interval: float  # the longest pause between two consecutive scans inside the log (s)

    @property
    def first(self) -> float:
        return self.scans[0].stamp

    @property
    def last(self) -> float:
        return self.scans[-1].stamp


@dataclass(frozen=True)
class Continuation:
    """The decision whether ``later`` continues ``earlier`` (paths), and why."""
    earlier: str
    later: str
    continues: bool
    reason: str
    gap_s: float
    odometry_chi2: float | None


def read_log(path, sensor, skip_bad: bool = False):
    """(LogSpan, reader stats) of one log read with the sensor settings of a config."""
    from .errors import InputError
    from .io.scans import read_scans

    reader = read_scans(path, scan_topic=sensor.scan_topic, odom_topic=sensor.odom_topic, skip_bad=skip_bad,
                        beam_spacing_deg=sensor.beam_spacing_deg, range_max=sensor.range_max,
                        check_stamps=sensor.check_stamps)
    scans = tuple(reader)
    if not scans:
        raise InputError(path, "no usable scans")
    stamps = np.array([s.stamp for s in scans])
    gaps = np.diff(stamps)
    return LogSpan(Path(path), scans, float(gaps.max()) if len(gaps) else 0.0), reader.stats


def continuation(a: LogSpan, b: LogSpan, config) -> Continuation:
    """Whether log ``b`` continues log ``a`` (see the module docstring for the rule)."""
    gap = b.first - a.last
    pause = max(a.max_interval, b.max_interval)
    base = dict(earlier=str(a.path), later=str(b.path), gap_s=float(gap))
    if not gap > 0:
        return Continuation(continues=False, reason=f"it starts {-gap:.3f} s before the other ends (overlap)",
                            odometry_chi2=None, **base)
    if gap > pause:
        return Continuation(continues=False, reason=f"pause of {gap:.3f} s between them, longer than any "
                                                     f"inside them ({pause:.3f} s)", odometry_chi2=None, **base)
    oa = [s.odom for s in a.scans[-2:]]
    ob = b.scans[0].odom
    if ob is None or any(o is None for o in oa):
        return Continuation(continues=True, reason="continuous in time (no odometry to compare)",
                            odometry_chi2=None, **base)
    last = np.zeros(3)
    if len(oa) == 2:  # the motion over the pause at the last velocity of a
        dt = a.scans[-1].stamp - a.scans[-2].stamp
        last = se2.log(se2.between(oa[0], oa[1]))
        step = last * (gap / dt if dt > 0 else 0.0)
        predicted = se2.compose(oa[1], se2.exp(step))
    else:
        step, predicted = np.zeros(3), oa[-1]
    # wheel-odometry noise of that motion, plus the extrapolation's own error: a reader holds the pose at a
    # log's ends (no sample beyond them), so the velocity may be off by one interval's motion
    cov = odometry.covariance(step, config.odometry) + np.diag(np.square(last))
    c2 = float(mahalanobis2(predicted, ob, cov))
    thr = gate_threshold(config.loop_closure)
    if not c2 <= thr:
        return Continuation(continues=False, reason=f"odometry jumps between them (chi2 {c2:.1f} > {thr:.1f})",
                            odometry_chi2=c2, **base)
    return Continuation(continues=True, reason=f"continuous in time and odometry (chi2 {c2:.2f})",
                        odometry_chi2=c2, **base)


def group_logs(spans: list, config) -> tuple[list, list]:
    """Order the logs by first stamp and group continuing ones → (groups of indices into ``spans``,
    the Continuation decisions between neighbours in that order)."""
    order = sorted(range(len(spans)), key=lambda k: spans[k].first)
    groups, decisions = [[order[0]]], []
    for prev, k in zip(order, order[1:]):
        d = continuation(spans[prev], spans[k], config)
        decisions.append(d)
        if d.continues:
            groups[-1].append(k)
        else:
            groups.append([k])
    return groups, decisions


def corrected_result(result, new_kf_poses):
    """``result`` with its keyframes moved to ``new_kf_poses``; each scan moves with the keyframe before it
    (its pose relative to that keyframe, which the tracking measured, is kept)."""
    old = np.asarray(result.keyframe_poses, float)
    new = np.asarray(new_kf_poses, float)
    owner = np.searchsorted(np.asarray(result.keyframe_indices), np.arange(len(result.stamps)), side="right") - 1
    owner = np.clip(owner, 0, len(old) - 1)
    poses = np.array([se2.compose(new[k], se2.between(old[k], p)) for k, p in zip(owner, result.poses)])
    return dataclasses.replace(result, poses=poses, keyframe_poses=new)


@dataclass(frozen=True)
class Session:
    """One session of a many-log run: its logs, its result (poses in the common frame when linked)."""
    index: int  # 1-based, in order of the first stamp
    logs: tuple  # absolute paths, in reading order
    result: object  # RunResult
    linked: bool  # in the common frame of session 1 (session 1 itself: True)
    linked_to: int | None  # the session it was linked to (None for session 1 and the unlinked)
    link: object | None  # backend.place_search.Link of the search that linked it (or failed last)


@dataclass(frozen=True)
class ManyResult:
    sessions: tuple  # of Session
    continuations: tuple  # of Continuation, between neighbours in stamp order
    graph: object | None  # the joint PoseGraph of the linked sessions (None: only one session)
    link_edges: int  # place-match edges in it
    optimizer_error: tuple | None  # (initial, final) error of the joint optimisation
    cross_loops: dict | None = None  # loop closures searched between linked sessions: tried/accepted/rejected/between_sessions


def run_many(paths, config, skip_bad: bool = False, progress: bool = False) -> ManyResult:
    """Read, group, run and link the logs ``paths`` (see the module docstring)."""
    import os

    from .pipeline import run_scans
    from .progress import Progress

    spans, stats = zip(*(read_log(p, config.sensor, skip_bad) for p in paths))
    groups, decisions = group_logs(list(spans), config)
    sessions = []
    for n, g in enumerate(groups, 1):
        logs = tuple(os.path.abspath(spans[k].path) for k in g)
        scans = [s for k in g for s in spans[k].scans]
        bar = Progress(len(scans), label=f"rsm-graph run: session {n}", unit="scans") if progress else None
        res = run_scans(scans, config, bar, source=logs[0])
        skipped = sum(stats[k].skipped for k in g)
        examples = tuple(e for k in g for e in stats[k].skipped_examples)[:5]
        res = dataclasses.replace(res, report=dataclasses.replace(
            res.report, logs=logs, skipped_malformed=skipped, skipped_examples=examples))
        sessions.append(Session(n, logs, res, n == 1, None, None))
    if len(sessions) == 1:
        return ManyResult(tuple(sessions), tuple(decisions), None, 0, None)
    return _link_all(sessions, tuple(decisions), config)


def _link_all(sessions: list, decisions: tuple, config) -> ManyResult:
    """Link every session it can to session 1's frame (directly or through another linked session), then
    optimise the linked ones as one graph."""
    from .backend.place_search import find_link

    frames = {0: np.zeros(3)}  # session index (0-based) → anchor_T_session
    links: dict[int, tuple] = {}  # session → (the session it was linked to, Link)
    last: dict[int, object] = {}
    changed = True
    while changed:
        changed = False
        for s in range(1, len(sessions)):
            if s in frames:
                continue
            for m in sorted(frames):
                link = find_link(sessions[m].result, sessions[s].result, config)
                last[s] = link
                if link.transform is not None:
                    frames[s] = se2.compose(frames[m], link.transform)
                    links[s] = (m, link)
                    changed = True
                    break
    graph, offsets, n_links = _joint_graph(sessions, frames, links)
    new_poses, err = _optimize_joint(graph, config)
    for key, p in zip(sorted(graph.nodes), new_poses):
        graph.nodes[key] = np.asarray(p, float)
    cross = _cross_session_loops(graph, sessions, offsets, links, config)
    if cross["accepted"]:
        new_poses, err = _optimize_joint(graph, config, reject=True)
        for key, p in zip(sorted(graph.nodes), new_poses):
            graph.nodes[key] = np.asarray(p, float)
    # loop edges between sessions left in the final graph (place matches and cross-session loop closures)
    cross["between_sessions"] = sum(1 for e in graph.edges if e.kind == "loop"
                                    and _session_of(e.i, offsets) != _session_of(e.j, offsets))
    out = []
    for k, s in enumerate(sessions):
        if k not in frames:
            out.append(dataclasses.replace(s, link=last.get(k)))
            continue
        o, n = offsets[k], len(s.result.keyframe_poses)
        res = corrected_result(s.result, new_poses[o:o + n])
        m = links.get(k)
        out.append(dataclasses.replace(s, result=res, linked=True, linked_to=None if m is None else m[0] + 1,
                                       link=None if m is None else m[1]))
    return ManyResult(tuple(out), decisions, graph, n_links, err, cross)


def _session_of(key: int, offsets: dict) -> int:
    return max((o, k) for k, o in offsets.items() if o <= key)[1]


def _cross_session_loops(graph, sessions, offsets: dict, links: dict, config) -> dict:
    """Add the verified loop closures between each linked session and the session it was linked to
    (:mod:`.backend.session_loops`, searched around the joint estimate in ``graph``) → their counts."""
    from .backend.session_loops import cross_loops, session_keyframes

    keys = sorted(graph.nodes)
    kf = {}
    for k, o in offsets.items():
        r = sessions[k].result
        kf[k] = session_keyframes(o, [graph.nodes[key] for key in keys[o:o + len(r.keyframe_poses)]],
                                  r.keyframe_scans, config)
    total = {"tried": 0, "accepted": 0, "rejected": {}}
    if not config.loop_closure.enabled:
        return total
    for s, (m, link) in links.items():
        found, counts = cross_loops(kf[m], kf[s], [(pm.place, pm.query) for pm in link.matches], config)
        for c in found:
            graph.add_edge(c.j, c.i, c.pose, c.covariance, "loop")
        total["tried"] += counts["tried"]
        total["accepted"] += counts["accepted"]
        for code, n in counts["rejected"].items():
            total["rejected"][code] = total["rejected"].get(code, 0) + n
    return total


def _joint_graph(sessions, frames: dict, links: dict):
    """One PoseGraph of the linked sessions (keys offset per session), their own edges and the place
    matches that linked them; nodes at the sessions' optima moved into the common frame."""
    from .graph import PoseGraph

    g = PoseGraph()
    offsets, o = {}, 0
    for k in sorted(frames):
        r = sessions[k].result
        offsets[k] = o
        keys = sorted(r.graph.nodes)
        index = {key: n for n, key in enumerate(keys)}
        for n, p in enumerate(r.keyframe_poses):
            g.add_node(o + n, se2.compose(frames[k], p))
        for e in r.graph.edges:
            g.add_edge(o + index[e.i], o + index[e.j], e.measurement, e.covariance, e.kind)
        o += len(r.keyframe_poses)
    n_links = 0
    for s, (m, link) in links.items():
        for pm in link.matches:
            g.add_edge(offsets[m] + pm.place, offsets[s] + pm.query, pm.pose, pm.covariance, "loop")
            n_links += 1
    return g, offsets, n_links


def _optimize_joint(graph, config, reject: bool = False):
    """The joint optimum (poses in key order) and (initial, final) error; the start if it fails. With
    ``reject``, loop edges the optimum rejects are dropped and the graph re-solved, as a run's final
    optimisation does (:meth:`.backend.loop_closer.LoopCloser.remove_inconsistent`)."""
    from .backend.loop_closer import LoopCloser
    from .backend.optimize import BackendError, optimize

    try:
        res = optimize(graph, config.backend)
        if reject:
            closer = LoopCloser(graph, config.loop_closure, config.matcher, config.backend, None,
                                config.preprocess.min_points, config.submap.keyframes)
            if closer.remove_inconsistent(res):
                res = optimize(graph, dataclasses.replace(config.backend, graduated=False), res.poses)
    except BackendError:
        return np.array([graph.nodes[k] for k in sorted(graph.nodes)]), None
    return np.asarray(res.poses), (res.initial_error, res.final_error)


def many_report(many: ManyResult) -> dict:
    """report.json of a many-session run folder: the sessions, how they were grouped and linked."""
    def link_dict(s: Session):
        if s.link is None:
            return None
        st = s.result.keyframe_stamps
        lt = {m.index: m for m in many.sessions}
        other = lt.get(s.linked_to)
        return {"reason": s.link.reason, "queries_tried": s.link.queries_tried, "hypotheses": s.link.hypotheses,
                "transform": None if s.link.transform is None else [float(v) for v in s.link.transform],
                "matches": [{"stamp": float(st[m.query]),
                             "place_stamp": None if other is None else float(other.result.keyframe_stamps[m.place]),
                             "inlier_ratio": round(m.inlier_ratio, 4)} for m in s.link.matches]}

    sessions = [{"session": s.index, "folder": f"session_{s.index}", "logs": list(s.logs),
                 "scans": s.result.report.scans, "keyframes": s.result.report.keyframes, "linked": s.linked,
                 "linked_to": s.linked_to, "link": link_dict(s)} for s in many.sessions]
    g = many.graph
    return {"sessions": sessions, "continuations": [dataclasses.asdict(c) for c in many.continuations],
            "unlinked": [s.index for s in many.sessions if not s.linked],
            "joint_graph": None if g is None else {
                "nodes": len(g.nodes), "edges": len(g.edges), "place_edges": many.link_edges,
                "cross_session_loops": many.cross_loops,
                "initial_error": None if many.optimizer_error is None else many.optimizer_error[0],
                "final_error": None if many.optimizer_error is None else many.optimizer_error[1]}}


def joint_map(linked):
    """(occupancy grid, note of its plan) of linked sessions' keyframes in the common frame, made as one
    run's map is (:func:`.outputs.keyframe_grid`): each session's moving-body labels, the change rule of
    the first session's config over the scans in session order (sessions are numbered by first stamp)."""
    from .outputs import keyframe_grid

    poses = np.vstack([s.result.keyframe_poses for s in linked])
    scans = [sc for s in linked for sc in s.result.keyframe_scans]
    labels = [lab for s in linked for lab in (s.result.keyframe_labels or [None] * len(s.result.keyframe_scans))]
    return keyframe_grid(poses, scans, labels, linked[0].result.config)


def write_many(many: ManyResult, out_dir, notes: list | None = None, inputs=()) -> Path:
    """The output folder of a many-session run, atomically: ``session_K/`` (a complete run folder per
    session, its poses in the common frame when linked), and the map.pgm/.yaml, trajectory.png and
    graph.g2o of the linked sessions together, and report.json (:func:`many_report`)."""
    from .atomic import atomic_directory, write_json
    from .io.g2o import write_g2o
    from .io.mapfile import write_map
    from .io.plot import plot_trajectory_png
    from .outputs import write_all

    out_dir = Path(out_dir)
    linked = [s for s in many.sessions if s.linked]
    with atomic_directory(out_dir, command="run", inputs=inputs) as tmp:
        for s in many.sessions:
            write_all(s.result, tmp / f"session_{s.index}", notes=notes, inputs=inputs)
        grid, note = joint_map(linked)
        if note and notes is not None:
            notes.append(note)
        write_map(grid, tmp / "map.pgm", tmp / "map.yaml")
        plot_trajectory_png(tmp / "trajectory.png", grid=grid,
                            trajectories={f"session {s.index}": s.result.poses for s in linked},
                            title=f"{len(linked)} linked session(s) of {len(many.sessions)}")
        if many.graph is not None:
            write_g2o(tmp / "graph.g2o", many.graph)
        write_json(tmp / "report.json", many_report(many))
    return out_dir
