"""The pipeline on every log we have, loop closures on and off, against each log's own odometry.

    nice -n 5 .venv/bin/python benchmarks/generalization.py                 # everything (~15 min CPU)
    nice -n 5 .venv/bin/python benchmarks/generalization.py --quick         # one log of each kind
    nice -n 5 .venv/bin/python benchmarks/generalization.py --logs corrected/fhw,sim/office-3

Logs (one table row per log and loop setting; the baseline is the log's odometry, scored in the same run):

* ``radish/NAME``: the three raw Freiburg bags with their wheel odometry (``configs/NAME.yaml`` supplies
  sensor facts only), scored with the benchmark's relations (mean translation error, Kümmerle et al. 2009).
* ``corrected/NAME``: the twelve SLAM-corrected CARMEN logs. Their pose fields are the corrected poses,
  so they are the reference, and the odometry the pipeline sees is *simulated* from them
  (``rsm_graph.sim.odometry_drift``: scale and heading biases, random walk, slips, jumps, dropouts drawn
  with magnitudes read off the raw bags' odometry; the statistics are printed at the start of a full
  run). The reference reaches the pipeline only through that corrupted odometry (``log_pose`` is
  removed from every scan). Score: ATE after SE(2) alignment.
* ``sim/WORLD-SEED``: the simulator's worlds with crowds (``office-3``: a group walks ahead down the
  corridor in the first 60 s), scored against the simulator's ground truth by ATE.
* ``wean/K`` (CMU Wean Hall, five runs) and ``neato`` (a ROS 2 bag): no ground-truth poses; scored by
  the agreement of the run's map with the reference map after one rigid alignment
  (``benchmarks/map_agreement.py``: fraction of occupied cells within 0.2 m, higher is better), and by
  jumps the odometry does not have; such a jump is the odometry's (``ref_events``) where the reference
  map fits the scan placed by the estimate better than placed by the odometry (:func:`map_events`).

Catastrophic event: within 5 s (one scan step on logs without a clock), the estimate's motion departs
from the reference's by more than 10° or 1 m. Where the odometry departs from the reference the same
way and the estimate agrees with the odometry, the event is counted apart as the reference's
(``ref_events``). On the Freiburg bags the reference is each relation under 5 s. CPU seconds are the
pipeline's only (one process), not the scoring's.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, median, shared_data, write_json  # noqa: E402

RADISH = ("aces", "fr079", "mit-csail")
CORRECTED = ("acapulco", "aces", "belgioioso", "csail", "edmonton", "fhw", "freiburg-079", "freiburg-101",
             "freiburg-campus", "infinite-corridor", "orebro", "seattle")
SIMS = {"office-3": ("office", 3, 60.0), "warehouse-1": ("warehouse", 1, 60.0), "corridor-0": ("corridor", 0, 60.0)}
WEAN = ("1", "2", "3", "4", "5")
QUICK = ("radish/mit-csail", "corrected/fhw", "corrected/csail", "sim/office-3", "wean/1")
WINDOW_S, MAX_XY, MAX_DEG = 5.0, 1.0, 10.0


def all_logs() -> list[str]:
    return ([f"radish/{n}" for n in RADISH] + [f"corrected/{n}" for n in CORRECTED]
            + [f"sim/{n}" for n in SIMS] + [f"wean/{n}" for n in WEAN] + ["neato"])


# ---- feeding a log with replaced odometry ---------------------------------------------------------

def with_odometry(scans, laser_odom) -> list:
    """The scans with their odometry replaced by ``laser_odom`` (N, 3, world_T_laser) and their stored log
    pose removed: the one place that knows how a Scan holds its odometry."""
    import dataclasses

    from rsm_graph import se2
    from rsm_graph.io.scan import with_odom

    out = []
    for s, p in zip(scans, laser_odom):
        base = se2.compose(p, se2.inverse(se2.from_pose2(s.laser_offset)))
        out.append(with_odom(dataclasses.replace(s, log_pose=None), base))
    return out


def laser_odometry(scans) -> np.ndarray:
    from rsm_graph import se2

    return np.array([se2.compose(se2.from_pose2(s.odom), se2.from_pose2(s.laser_offset)) for s in scans])


def clock(stamps):
    """The stamps if they are strictly increasing (a usable clock), else None."""
    st = np.asarray(stamps, dtype=float)
    return st if len(st) > 1 and np.all(np.diff(st) > 0) else None


# ---- scoring ----------------------------------------------------------------------------------------

def dense_events(est, odom, ref, stamps) -> tuple[list, list]:
    """(events, reference's events) against a reference pose at every scan."""
    from rsm_graph.jumps import group, window_errors

    i, j, t, r = window_errors(ref, est, stamps, WINDOW_S)
    _, _, to, ro = window_errors(ref, odom, stamps, WINDOW_S)
    _, _, te, re_ = window_errors(odom, est, stamps, WINDOW_S)
    bad = (t > MAX_XY) | (r > MAX_DEG)
    refs = bad & ((to > MAX_XY) | (ro > MAX_DEG)) & (te <= MAX_XY) & (re_ <= MAX_DEG)
    return group(i, j, t, r, bad & ~refs, stamps), group(i, j, t, r, refs, stamps)


def relation_events(stamps, est, odom, relations) -> tuple[list, list]:
    """Events on the Freiburg relations spanning at most WINDOW_S (the bags' only reference)."""
    from rsm_graph import se2
    from rsm_graph.jumps import Jump
    from rsm_graph.metrics import nearest_index

    i1 = nearest_index(stamps, relations.t1, 1e-3)
    i2 = nearest_index(stamps, relations.t2, 1e-3)
    ok = (i1 >= 0) & (i2 >= 0) & (relations.t2 - relations.t1 <= WINDOW_S)
    a, b, rel = i1[ok], i2[ok], relations.rel[ok]

    def err(x, y):
        e = se2.between(x, y)
        return np.hypot(e[:, 0], e[:, 1]), np.degrees(np.abs(se2.wrap_angle(e[:, 2])))

    t, r = err(rel, se2.between(est[a], est[b]))
    to, ro = err(rel, se2.between(odom[a], odom[b]))
    te, re_ = err(se2.between(odom[a], odom[b]), se2.between(est[a], est[b]))
    bad = (t > MAX_XY) | (r > MAX_DEG)
    refs = bad & ((to > MAX_XY) | (ro > MAX_DEG)) & (te <= MAX_XY) & (re_ <= MAX_DEG)
    out = ([], [])
    last = [-1e18, -1e18]
    for k in np.argsort(stamps[a]):
        if not bad[k]:
            continue
        w = 1 if refs[k] else 0
        if stamps[a[k]] - last[w] > WINDOW_S:  # relations overlapping in time describe one event
            out[w].append(Jump(int(a[k]), int(b[k]), float(stamps[b[k]]), float(t[k]), float(r[k])))
        last[w] = stamps[a[k]]
    return out


def map_events(scans, est, odom, found, reference_points, alignment) -> tuple[list, list]:
    """(events, reference's events) of a log scored by its map, where the odometry is the only motion
    reference: a jump of the estimate against the odometry (``found``) is the odometry's when the reference
    map says so, i.e. when the window's last scan, placed by the estimate, has more of its points within
    0.2 m of the reference map's occupied cells than placed where the odometry's motion over the window
    puts it from the estimate's pose at the window's start (``alignment``: the run's map to the reference,
    as :func:`map_agreement.agreement` returns it)."""
    from scipy.spatial import cKDTree

    from rsm_graph import se2

    ref = reference_points * np.array([1.0, -1.0]) if alignment["mirrored"] else reference_points
    tree = cKDTree(ref)
    to_ref = np.asarray(alignment["alignment"], dtype=float)

    def fit(pose, scan):
        d, _ = tree.query(se2.transform_points(se2.compose(to_ref, pose), scan.points()))
        return float(np.mean(d <= 0.2)) if len(d) else 0.0

    out = ([], [])
    for e in found:
        by_odometry = se2.compose(est[e.start], se2.between(odom[e.start], odom[e.end]))
        out[1 if fit(est[e.end], scans[e.end]) > fit(by_odometry, scans[e.end]) else 0].append(e)
    return out


def _events_json(evs, limit=5):
    return [{"scan": e.end, "stamp": None if not np.isfinite(e.stamp) else round(e.stamp, 3),
             "translation_m": round(e.translation_m, 3), "rotation_deg": round(e.rotation_deg, 2)}
            for e in sorted(evs, key=lambda e: -(e.translation_m + e.rotation_deg / 10))[:limit]]


# ---- one job ----------------------------------------------------------------------------------------

def _config(loops: bool, per_log=None, clockless=False, extra=()):
    """The defaults (plus a per-log file of sensor facts), loop closures on or off, and ``extra``
    (``section.key=value`` settings of the whole run, e.g. for a parameter's curve)."""
    import yaml

    from rsm_graph.pipeline import load_config

    over = {"loop_closure": {"enabled": loops}, "output": {"map": False, "png": False}}
    if clockless:
        over["sensor"] = {"check_stamps": False}
    for item in extra:
        key, _, value = item.partition("=")
        *sections, last = key.split(".")
        node = over
        for sec in sections:
            node = node.setdefault(sec, {})
        node[last] = yaml.safe_load(value)
    return load_config(per_log, over)


def _run(scans, cfg):
    from rsm_graph.pipeline import run_scans

    c0 = time.process_time()
    res = run_scans(scans, cfg)
    return res, time.process_time() - c0


def _load(log: str):
    """(scans fed to the pipeline, odometry (N,3) laser, reference (N,3) or relations, kind, per-log config)."""
    from rsm_graph.io.scans import read_scans

    data = shared_data()
    group, _, name = log.partition("/")
    if group == "radish":
        from rsm_graph.io.relations import read_relations
        from rsm_graph.pipeline import load_config

        per_log = REPO / "configs" / f"{name}.yaml"
        s = load_config(per_log).sensor
        scans = [sc for sc in read_scans(data / "radish" / name / f"{name}.orig.bag", scan_topic=s.scan_topic,
                                         odom_topic=s.odom_topic, beam_spacing_deg=s.beam_spacing_deg,
                                         range_max=s.range_max)]
        rel = read_relations(data / "radish" / name / f"{name}.relations")
        return scans, laser_odometry(scans), rel, "relations", per_log
    if group == "corrected":
        from rsm_graph import se2
        from rsm_graph.sim.odometry_drift import drift_odometry

        scans = list(read_scans(data / "radish-corrected" / f"{name}-corrected.log.gz", check_stamps=False))
        ref = np.array([se2.from_pose2(s.log_pose) for s in scans])
        odom = drift_odometry(ref, seed=zlib.crc32(name.encode())).poses
        return with_odometry(scans, odom), odom, ref, "ate", None
    if group == "sim":
        from rsm_graph.sim.lidar import laser_pose
        from rsm_graph.sim.simulate import SimConfig, generate, to_scans
        from rsm_graph.sim.world import load_world

        world, seed, duration = SIMS[name]
        slog = generate(load_world(world), SimConfig(duration=duration), seed)
        return to_scans(slog), laser_pose(slog.odom, slog.lidar), slog.laser_truth(), "ate", None
    if group == "wean":
        from wean import read_wean_log, read_wean_map
        from map_agreement import grid_points

        scans = read_wean_log(data / "extra-raw" / "cmu-wean" / f"robotdata{name}.log.gz")
        occ, res = read_wean_map(data / "extra-raw" / "cmu-wean" / "wean.dat.gz")
        return scans, laser_odometry(scans), grid_points(occ, res), "map", None
    if log == "neato":
        from rsm_graph.io.mapfile import read_pgm

        folder = data / "extra-raw" / "neato-mac-floor1-take2"
        scans = list(read_scans(folder))
        img = read_pgm(folder / "mac_1st_floor_final.pgm")
        from map_agreement import grid_points

        occ = (255 - img[::-1].astype(float)) / 255 > 0.65  # map_server trinary: row 0 is the top
        return scans, laser_odometry(scans), grid_points(occ, 0.03), "map", None
    raise SystemExit(f"unknown log {log!r}; choose from {', '.join(all_logs())}")


def run_job(job) -> dict:
    log, loops, extra = job
    from rsm_graph.metrics import ate, relation_error

    scans, odom, ref, kind, per_log = _load(log)
    stamps_in = np.array([s.stamp for s in scans])
    st = clock(stamps_in)
    res, cpu = _run(scans, _config(loops, per_log, clockless=st is None, extra=extra))
    est = res.poses
    row = {"log": log, "loops": loops, "scans": len(scans), "cpu_s": round(cpu, 1), "kind": kind,
           "torn_intervals": len(res.report.torn_intervals),
           "unsupported_jumps": len(res.report.unsupported_jumps)}
    if kind == "relations":
        e, eo = relation_error(res.stamps, est, ref), relation_error(stamps_in, odom, ref)
        evs, refs = relation_events(stamps_in, est, odom, ref)
        row.update(metric="relation m", error=e.trans_mean, rot_deg=e.rot_mean_deg, odom_error=eo.trans_mean,
                   odom_rot_deg=eo.rot_mean_deg)
    elif kind == "ate":
        a, ao = ate(est, ref), ate(odom, ref)
        evs, refs = dense_events(est, odom, ref, st)
        row.update(metric="ATE m", error=a.rmse, rot_deg=a.rot_rmse_deg, odom_error=ao.rmse,
                   odom_rot_deg=ao.rot_rmse_deg)
    else:
        from map_agreement import agreement, run_map_points
        from rsm_graph.jumps import jumps

        m = agreement(run_map_points(scans, est), ref)
        mo = agreement(run_map_points(scans, odom), ref)
        evs, refs = map_events(scans, est, odom, jumps(odom, est, st, WINDOW_S, MAX_XY, MAX_DEG), ref, m)
        row.update(metric="map agree", error=m["fraction"], odom_error=mo["fraction"], mirrored=m["mirrored"])
    row.update(events=len(evs), ref_events=len(refs), event_list=_events_json(evs),
               ref_event_list=_events_json(refs))
    return row


def drift_statistics() -> list[dict]:
    """The raw Freiburg odometry's error statistics the drift model's magnitudes were read from."""
    from dataclasses import asdict

    from rsm_graph.io.relations import read_relations
    from rsm_graph.io.scans import read_scans
    from rsm_graph.sim.odometry_drift import odometry_error_stats

    out = []
    for name in RADISH:
        folder = shared_data() / "radish" / name
        scans = [s for s in read_scans(folder / f"{name}.orig.bag") if s.odom is not None]
        stats = odometry_error_stats([s.stamp for s in scans], laser_odometry(scans),
                                     read_relations(folder / f"{name}.relations"))
        out.append({"log": name, **asdict(stats)})
    return out


def _better(row) -> bool:
    return row["error"] >= row["odom_error"] if row["kind"] == "map" else row["error"] <= row["odom_error"]


def print_table(rows) -> None:
    print(f"{'log':26s} {'loops':5s} {'metric':10s} {'pipeline':>9s} {'odometry':>9s} {'ratio':>6s} "
          f"{'events':>6s} {'ref ev':>6s} {'torn':>4s} {'unsup':>5s} {'cpu s':>6s}  worst event")
    for r in rows:
        ratio = r["error"] / r["odom_error"] if r["odom_error"] else float("nan")
        worst = r["event_list"][0] if r["event_list"] else None
        w = "" if worst is None else (f"scan {worst['scan']} t={worst['stamp']}: {worst['translation_m']:.2f} m, "
                                      f"{worst['rotation_deg']:.1f}°")
        print(f"{r['log']:26s} {'on' if r['loops'] else 'off':5s} {r['metric']:10s} {r['error']:9.4f} "
              f"{r['odom_error']:9.4f} {ratio:6.2f} {r['events']:6d} {r['ref_events']:6d} "
              f"{r['torn_intervals']:4d} {r['unsupported_jumps']:5d} {r['cpu_s']:6.1f}  {w}")
    for loops in (True, False):
        sel = [r for r in rows if r["loops"] == loops]
        if not sel:
            continue
        ratios = [r["error"] / r["odom_error"] for r in sel if r["kind"] != "map" and r["odom_error"]]
        print(f"loops {'on ' if loops else 'off'}: {sum(r['events'] for r in sel)} catastrophic events on "
              f"{sum(r['events'] > 0 for r in sel)} / {len(sel)} logs; at or better than odometry on "
              f"{sum(_better(r) for r in sel)} / {len(sel)}; median error ratio (pipeline / odometry, "
              f"error metrics) {median(ratios):.3f}; CPU {sum(r['cpu_s'] for r in sel):.0f} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    ap.add_argument("--logs", default=None, help="comma list of logs (see the docstring), or substrings of them")
    ap.add_argument("--loops", choices=("both", "on", "off"), default="both")
    ap.add_argument("--workers", type=int, default=2, help="process pool size (at most 2)")
    ap.add_argument("--json", default=str(REPO / "out" / "generalization.json"), help="JSON output")
    ap.add_argument("--no-stats", action="store_true", help="skip the raw odometry statistics")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a pipeline setting for every run, e.g. motion_prior.override_inlier_ratio=0.9")
    args = ap.parse_args(argv)
    logs = all_logs()
    if args.quick:
        logs = list(QUICK)
    elif args.logs:
        want = args.logs.split(",")
        logs = [l for l in logs if any(w == l or w in l for w in want)]
        if not logs:
            raise SystemExit(f"--logs {args.logs}: no such log; choose from {', '.join(all_logs())}")
    loops = {"both": (True, False), "on": (True,), "off": (False,)}[args.loops]
    jobs = [(l, lp, tuple(args.set)) for l in logs for lp in loops]
    t0 = time.perf_counter()
    stats = [] if (args.quick or args.no_stats) else drift_statistics()
    for s in stats:
        print(f"raw odometry {s['log']:10s}: distance ratio {s['distance_ratio_median']:.3f}, heading error "
              f"{s['heading_err_deg_per_m_median']:.2f}°/m, {s['heading_err_per_rad_median']:.3f} per rad turned, "
              f"translation {s['trans_err_per_m_median']:.3f} per m; signed heading bias {s['heading_bias_deg_per_m']:.2f}°/m "
              f"(σ {s['heading_sigma_deg']:.2f}°), turn bias {s['turn_bias']:.3f} (σ {s['turn_sigma']:.3f}); {s['jumps']} / {s['short_relations']} short "
              f"relations with >10° or >1 m; {100 * s['frozen_fraction']:.1f} % frozen increments")
    with ProcessPoolExecutor(max(1, min(2, args.workers))) as ex:
        rows = []
        for row in ex.map(run_job, jobs):
            rows.append(row)
            print(f"  done {row['log']} loops {'on' if row['loops'] else 'off'}: {row['metric']} "
                  f"{row['error']:.4f} vs odometry {row['odom_error']:.4f}, {row['events']} events, "
                  f"{row['cpu_s']} s", flush=True)
    print_table(rows)
    write_json(args.json, "generalization", {"rows": rows, "odometry_statistics": stats, "settings": args.set,
                                             "wall_s": round(time.perf_counter() - t0, 1)})
    print(f"{time.perf_counter() - t0:.0f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
