"""Many logs, one run (rsm_graph/sessions.py): a split log against the whole, and two sessions against one.

1. **Split.** A log cut in two files at a scan stamp, run as `rsm-graph run A B`, against the whole log:
   the largest difference of any scan pose (translation, rotation). Freiburg bags (ROS1, split with
   rosbags' writer, /tf_static in both halves) and the embedded demo log (CARMEN, split between lines).
2. **Sessions.** One simulated drive over a world's route, cut where it passes a waypoint into two sessions
   recorded apart: the second starts where the first ended, 10 minutes later, with its odometry restarted
   at zero (a robot switched off and on), so nothing but the scans relates the two. Run as two sessions
   (linked by the global place search) and, as the baseline, the same drive as one session (same scans,
   same noise). ATE (one rigid alignment for all
   poses of all sessions against the ground truth) of both; the target is sessions ≤ 1.5 × single.

    .venv/bin/python benchmarks/sessions.py [--bags mit-csail fr079] [--worlds warehouse office] [--seeds 1]

Prints both and writes benchmarks/results/sessions.json.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, SHARED_DATA, Timer, write_json  # noqa: E402

CONFIGS = {"mit-csail": "configs/mit-csail.yaml", "aces": "configs/aces.yaml", "fr079": "configs/fr079.yaml"}


def split_bag(bag: Path, out_a: Path, out_b: Path, at_fraction: float = 0.5) -> float:
    """Write the messages of a ROS1 bag before / from a time into two bags (latched /tf_static in both);
    returns the split time (ns)."""
    from rosbags.rosbag1 import Reader, Writer

    with Reader(bag) as r:
        t_split = int(r.start_time + at_fraction * (r.end_time - r.start_time))
        with Writer(out_a) as wa, Writer(out_b) as wb:
            conns = {}
            for c in r.connections:
                ext = c.ext
                conns[c.id] = tuple(w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest,
                                                     callerid=ext.callerid, latching=ext.latching)
                                    for w in (wa, wb))
            for c, t, raw in r.messages():
                a, b = conns[c.id]
                if c.topic == "/tf_static":
                    wa.write(a, t, raw)
                    wb.write(b, t, raw)
                elif t < t_split:
                    wa.write(a, t, raw)
                else:
                    wb.write(b, t, raw)
    return t_split


def split_carmen(log: Path, out_a: Path, out_b: Path) -> None:
    """The lines of a CARMEN log up to the middle laser line into one file, the rest into another."""
    import gzip

    with gzip.open(log, "rt") as fh:
        lines = fh.readlines()
    laser = [k for k, ln in enumerate(lines) if ln.startswith(("ROBOTLASER1", "FLASER"))]
    cut = laser[len(laser) // 2]
    for path, part in ((out_a, lines[:cut]), (out_b, lines[cut:])):
        with gzip.open(path, "wt") as fh:
            fh.writelines(part)


def run_cli(logs, out: Path, config=None) -> None:
    from rsm_graph import cli

    argv = ["run", *map(str, logs), "--out", str(out), "--no-progress"] + (["--config", str(config)] if config else [])
    code = cli.main(argv)
    if code != 0:
        raise SystemExit(f"rsm-graph {' '.join(argv)} failed ({code})")


def pose_difference(a: Path, b: Path) -> dict:
    from rsm_graph import se2
    from rsm_graph.io.tum import read_tum

    ta, pa = read_tum(a)
    tb, pb = read_tum(b)
    if not np.array_equal(ta, tb):
        return {"same_stamps": False, "scans": [len(ta), len(tb)]}
    d = se2.between(pa, pb)
    return {"same_stamps": True, "scans": len(ta), "max_translation_m": float(np.hypot(d[:, 0], d[:, 1]).max()),
            "max_rotation_deg": float(np.degrees(np.abs(d[:, 2]).max()))}


def split_case(name: str, log: Path, tmp: Path, config=None) -> dict:
    halves = (tmp / f"{name}.a{log.suffix if log.suffix == '.bag' else '.clf.gz'}",
              tmp / f"{name}.b{log.suffix if log.suffix == '.bag' else '.clf.gz'}")
    (split_bag if log.suffix == ".bag" else split_carmen)(log, *halves)
    with Timer() as tw:
        run_cli([log], tmp / f"{name}_whole", config)
    with Timer() as ts:
        run_cli(halves, tmp / f"{name}_split", config)
    res = pose_difference(tmp / f"{name}_whole" / "trajectory.tum", tmp / f"{name}_split" / "trajectory.tum")
    res.update(whole_s=round(tw.seconds, 1), split_s=round(ts.seconds, 1))
    return res


def passing_index(truth_xy: np.ndarray, route: np.ndarray, waypoint: int, near: float = 0.5) -> int:
    """The scan at which the robot, driving ``route`` in order, comes closest to waypoint ``waypoint``
    (each earlier waypoint passed first, so a route that revisits a place is cut at the right pass)."""
    at = 0
    for w in range(1, waypoint + 1):
        d = np.hypot(*(truth_xy[at:] - route[w]).T)
        close = np.flatnonzero(d < near)
        if not len(close):
            raise SystemExit(f"the simulated robot never came within {near} m of waypoint {w}")
        first = close[0]
        end = first + (np.argmax(d[first:] >= near) if np.any(d[first:] >= near) else len(d) - first)
        at += first + int(np.argmin(d[first:end]))
    return at


def cut_log(log, start: int, stop: int, shift: float = 0.0):
    """Scans [start, stop) of a simulated log as a log of their own, stamps shifted by ``shift`` s."""
    sl = slice(start, stop)
    t0, t1 = log.stamps[start], log.stamps[stop - 1]
    rel = log.relations
    rel = rel[(rel[:, 0] >= t0) & (rel[:, 1] <= t1) & (rel[:, 0] <= t1) & (rel[:, 1] >= t0)].copy()
    rel[:, :2] += shift
    return dataclasses.replace(log, stamps=np.round(log.stamps[sl] + shift, 6), truth=log.truth[sl],
                               odom=log.odom[sl], ranges=log.ranges[sl], on_mover=log.on_mover[sl],
                               relations=rel)


def session_logs(world_name: str, seed: int, cut: int, tmp: Path):
    """(whole-route log paths, two-session log paths, ground truth per path) of one world.

    One simulated drive over the world's route; the two sessions are that drive cut at the scan where it
    passes waypoint ``cut``: the same scans, noise and route as the single session, so the ratio of their
    ATEs measures what the split costs and nothing else. The second session is recorded apart: its stamps
    10 minutes later and its odometry restarted at zero (a robot switched off and on), so nothing but the
    scans relates it to the first."""
    from rsm_graph import se2
    from rsm_graph.sim.simulate import SimConfig, generate, write_log
    from rsm_graph.sim.world import load_world

    world = load_world(world_name)
    whole = generate(world, SimConfig(), seed)
    k = passing_index(whole.truth[:, :2], np.asarray(world.route), cut)
    first = cut_log(whole, 0, k + 1)
    second = cut_log(whole, k + 1, len(whole.stamps), shift=600.0)
    second = dataclasses.replace(second, odom=se2.compose(se2.inverse(second.odom[0]), second.odom))
    paths = {}
    for name, log in (("whole", whole), ("s1", first), ("s2", second)):
        p = write_log(log, tmp, f"{world_name}_{name}")
        paths[name] = (p["log"], log.stamps, log.laser_truth())
    return paths


def ate_of(trajectories, truths) -> dict:
    """ATE over all sessions' poses with one rigid alignment (the sessions must share one frame)."""
    from rsm_graph.io.tum import read_tum
    from rsm_graph.metrics import ate

    est, ref = [], []
    for traj, (stamps, truth) in zip(trajectories, truths):
        t, p = read_tum(traj)
        idx = np.searchsorted(stamps, t)
        assert np.allclose(stamps[idx], t)
        est.append(p)
        ref.append(truth[idx])
    a = ate(np.vstack(est), np.vstack(ref))
    return {"ate_rmse_m": a.rmse, "ate_max_m": a.max, "rot_rmse_deg": a.rot_rmse_deg, "poses": a.n}


def sessions_case(world: str, seed: int, cut: int, tmp: Path) -> dict:
    import json

    paths = session_logs(world, seed, cut, tmp)
    with Timer() as t1:
        run_cli([paths["whole"][0]], tmp / f"{world}_single")
    single = ate_of([tmp / f"{world}_single" / "trajectory.tum"], [paths["whole"][1:]])
    with Timer() as t2:
        run_cli([paths["s1"][0], paths["s2"][0]], tmp / f"{world}_sessions")
    report = json.loads((tmp / f"{world}_sessions" / "report.json").read_text())
    linked = [s["linked"] for s in report["sessions"]]
    out = {"seed": seed, "cut_waypoint": cut, "single": dict(single, seconds=round(t1.seconds, 1)),
           "sessions_linked": linked, "link": report["sessions"][1]["link"], "joint_graph": report["joint_graph"]}
    if all(linked):
        both = ate_of([tmp / f"{world}_sessions" / f"session_{k}" / "trajectory.tum" for k in (1, 2)],
                      [paths["s1"][1:], paths["s2"][1:]])
        out["sessions"] = dict(both, seconds=round(t2.seconds, 1))
        out["ratio"] = both["ate_rmse_m"] / single["ate_rmse_m"]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", nargs="*", default=["mit-csail", "fr079"], help="Freiburg bags to split")
    ap.add_argument("--worlds", nargs="*", default=["warehouse", "office"],
                    help="simulated worlds for the two sessions")
    ap.add_argument("--seeds", nargs="*", type=int, default=[1])
    ap.add_argument("--no-demo", action="store_true", help="skip splitting the embedded demo log")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "sessions.json"))
    args = ap.parse_args()
    # the waypoint where the first session ends and the second starts (away from the first one's start)
    cuts = {"office": 6, "warehouse": 3}
    results = {"split": {}, "sessions": {}}
    with tempfile.TemporaryDirectory(prefix="rsm_sessions_") as d:
        tmp = Path(d)
        demo = REPO / "data" / "demo.clf.gz"
        for name in ([] if args.no_demo else ["demo"]) + list(args.bags):
            log = demo if name == "demo" else SHARED_DATA / "radish" / name / f"{name}.orig.bag"
            cfg = None if name == "demo" else REPO / CONFIGS[name]
            r = split_case(name, log, tmp, cfg)
            results["split"][name] = r
            print(f"split {name}: {r}", flush=True)
        for world in args.worlds:
            for seed in args.seeds:
                r = sessions_case(world, seed, cuts[world], tmp)
                results["sessions"][f"{world}/{seed}"] = r
                print(f"sessions {world} seed {seed}: single ATE {r['single']['ate_rmse_m']:.3f} m, "
                      + (f"two sessions ATE {r['sessions']['ate_rmse_m']:.3f} m, ratio {r['ratio']:.2f}"
                         if "sessions" in r else f"NOT linked: {r['link']}"), flush=True)
    old = Path(args.out)
    if not results["split"] and old.is_file():
        # splitting not measured in this run: the previous file's split results are kept, with their origin
        prev = json.loads(old.read_text())
        results["split"] = prev["results"].get("split", {})
        results["split_from"] = prev["results"].get("split_from") or {"command": prev["command"],
                                                                        "commit": prev["commit"]}
    write_json(args.out, "sessions", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
