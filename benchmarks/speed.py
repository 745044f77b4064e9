"""CPU and wall time per stage: the three Freiburg bags and simulated dense logs, baseline and new path.

    .venv/bin/python benchmarks/speed.py --quick      # mit-csail and a 10-minute dense log (a few minutes)
    .venv/bin/python benchmarks/speed.py              # the three bags, the 45-minute dense log, the curve
    .venv/bin/python benchmarks/speed.py --logs aces --minutes 0 --curve 0   # one bag only
    .venv/bin/python benchmarks/speed.py --json benchmarks/results/speed.json
    .venv/bin/python benchmarks/speed.py --logs mit-csail --minutes 0 --curve 0 --workers 2   # + 1 vs 2 workers

Every log runs twice in the same process, one after the other: "baseline" restores the earlier settings
through config overrides (every re-optimisation a batch Levenberg–Marquardt solve of the whole graph, the map
from every return, the correlative search scoring beams only) and "new" is the defaults. CPU is ``time.process_time`` of this single process
(the honest measure on a shared machine); wall time is shown beside it. "x real" = log duration / CPU
seconds. The relation errors (Kümmerle et al. 2009) show the speed-up did not cost accuracy.

Simulated logs (benchmarks/dense_floor.py): a 30 × 30 m floor of 3 × 3 rooms, 5 Hz scans, a random tour
from room to room with many revisits. ``--minutes M`` runs one M-minute log; ``--curve 10,20,40,80`` runs
logs of those lengths on the same tour (each driving the first part of the next) and prints CPU per minute of log: cost
linear in the log's length keeps it flat (bar: the longest within 1.3x of the shortest).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import REPO, shared_data, write_json  # noqa: E402

#: the settings at the start of this release, as overrides of the defaults: batch re-optimisations, the map
#: from every return (no persistence labels of the keyframes), the correlative search on beam counts only
BASELINE = {"loop_closure": {"reoptimizer": "lm"}, "dynamics": {"static_map": False},
            "matcher": {"search_thinned": False}}
STAGES = ("read", "matching", "loop_closure", "optimization", "poses")
BAR_REAL_TIME, BAR_LINEAR = 80.0, 1.3


def _run(scans_or_log, cfg, relations):
    from rsm_graph.metrics import relation_error
    from rsm_graph.pipeline import run_pipeline, run_scans

    t0, c0 = time.perf_counter(), time.process_time()
    if isinstance(scans_or_log, Path):
        res = run_pipeline(scans_or_log, cfg, progress=False)
    else:
        res = run_scans(scans_or_log, cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    e = relation_error(res.stamps, res.poses, relations)
    r = res.report
    return dict(cpu_s=cpu, wall_s=wall, duration_s=r.duration_s, x_real=r.duration_s / cpu, scans=r.scans,
                keyframes=r.keyframes, loops=r.loop_closures.kept, reoptimizations=r.loop_closures.intermediate_optimizations,
                trans_m=e.trans_mean, rot_deg=e.rot_mean_deg, stage_cpu_s=dict(r.cpu_s), stage_wall_s=dict(r.timings_s))


def _print(name, variant, row):
    st = " ".join(f"{k[:5]} {row['stage_cpu_s'].get(k, 0.0):6.1f}" for k in STAGES)
    print(f"{name:14s} {variant:8s} {row['trans_m']:7.4f} {row['rot_deg']:6.3f} {row['loops']:5d} "
          f"{row['reoptimizations']:4d} {row['cpu_s']:7.1f} {row['wall_s']:7.1f} {row['x_real']:6.1f}  {st}", flush=True)


def _both(name, source, relations, base_cfg, overrides_base, overrides_new, rows):
    from rsm_graph.config import load_config

    out = {}
    for variant, over in (("baseline", overrides_base), ("new", overrides_new)):
        cfg = load_config(base_cfg, over)
        src = source if isinstance(source, Path) else source()
        out[variant] = row = _run(src, cfg, relations)
        _print(name, variant, row)
    out["cpu_speedup"] = out["baseline"]["cpu_s"] / out["new"]["cpu_s"]
    print(f"{name:14s} {'':8s} CPU speed-up {out['cpu_speedup']:.2f}x", flush=True)
    rows[name] = out
    return out


def _workers(name, data, n, repeats):
    """Wall time of the defaults with 1 and ``n`` workers on bag ``name``, run alternately (1, n, 1, n, …,
    fairer on a shared machine than one block after the other), and whether the outputs are the same."""
    import hashlib
    import statistics

    from rsm_graph.config import load_config
    from rsm_graph.pipeline import run_pipeline

    walls, digests = {1: [], n: []}, {1: set(), n: set()}
    for _ in range(repeats):
        for w in (1, n):
            cfg = load_config(REPO / "configs" / f"{name}.yaml", {"workers": w})
            t0 = time.perf_counter()
            res = run_pipeline(data / name / f"{name}.orig.bag", cfg, progress=False)
            walls[w].append(time.perf_counter() - t0)
            h = hashlib.sha256(np.ascontiguousarray(res.poses).tobytes())
            for m in res.keyframe_labels or ():
                h.update(np.ascontiguousarray(m).tobytes())
            digests[w].add(h.hexdigest())
            print(f"{name:14s} workers {w}: wall {walls[w][-1]:7.1f} s", flush=True)
    med = {w: statistics.median(v) for w, v in walls.items()}
    same = len(digests[1] | digests[n]) == 1
    print(f"{name:14s} {n} workers: {med[1] / med[n]:.2f}x the wall speed of 1 (medians {med[1]:.1f} / {med[n]:.1f} s, "
          f"{repeats} pairs); poses and map labels {'identical' if same else 'DIFFER'}", flush=True)
    return dict(workers=n, wall_s={str(w): v for w, v in walls.items()}, speedup=med[1] / med[n], identical=same)


def _sim(minutes: float):
    """(scans factory, relations) of a ``minutes`` dense log; the scans are built once per call."""
    from dense_floor import dense_log
    from rsm_graph.io.relations import Relations
    from rsm_graph.sim.simulate import to_scans

    log = dense_log(minutes)
    rel = Relations(t1=log.relations[:, 0].copy(), t2=log.relations[:, 1].copy(), rel=log.relations[:, 2:].copy())
    return (lambda: to_scans(log)), rel


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="mit-csail, a 10-minute dense log, no curve")
    ap.add_argument("--logs", default="aces,fr079,mit-csail", help="Freiburg bags (empty: none)")
    ap.add_argument("--minutes", type=float, default=45.0, help="the dense simulated log's length (0: none)")
    ap.add_argument("--curve", default="10,20,40,80", help="dense log lengths (minutes) of the cost curve (0: none)")
    ap.add_argument("--workers", type=int, default=0, metavar="N",
                    help="also time the first bag with 1 and N workers, alternately (0: not)")
    ap.add_argument("--repeats", type=int, default=2, help="... this many pairs; the medians are compared")
    ap.add_argument("--json", metavar="PATH", help="also write every row to PATH")
    args = ap.parse_args(argv)
    from rsm_graph.io.relations import read_relations

    logs = ["mit-csail"] if args.quick else [x for x in args.logs.split(",") if x]
    minutes = 10.0 if args.quick else args.minutes
    curve = [] if args.quick else [float(x) for x in args.curve.split(",") if float(x) > 0]
    print(f"{'log':14s} {'variant':8s} {'trans m':>7s} {'rot °':>6s} {'loops':>5s} {'reop':>4s} {'cpu s':>7s} "
          f"{'wall s':>7s} {'x real':>6s}  CPU s per stage")
    rows, results = {}, {"bags": {}, "dense": {}, "curve": {}}

    def save(res):  # after every log, so that an interrupted run keeps what it measured
        if args.json:
            write_json(args.json, "speed", dict(res, baseline_overrides=BASELINE))
    data = shared_data() / "radish"
    for name in logs:
        per_log = REPO / "configs" / f"{name}.yaml"
        rel = read_relations(data / name / f"{name}.relations")
        out = _both(name, data / name / f"{name}.orig.bag", rel, per_log, BASELINE, {}, rows)
        ok = out["new"]["x_real"] >= BAR_REAL_TIME
        print(f"{name:14s} {'':8s} new {out['new']['x_real']:.1f}x real time on one core "
              f"(bar {BAR_REAL_TIME:g}x: {'met' if ok else 'NOT met'})")
        results["bags"][name] = out
        save(results)
    if args.workers > 1 and logs:
        results["workers"] = _workers(logs[0], data, args.workers, args.repeats)
        save(results)
    default = REPO / "configs" / "default.yaml"
    if minutes > 0:
        scans, rel = _sim(minutes)
        results["dense"] = _both(f"dense {minutes:g} min", scans, rel, default, BASELINE, {}, rows)
        save(results)
    for m in curve:
        scans, rel = _sim(m)
        results["curve"][f"{m:g}"] = _both(f"curve {m:g} min", scans, rel, default, BASELINE, {}, rows)
        save(results)
    if curve:
        print("\nlinear cost: CPU seconds per minute of log")
        for variant in ("baseline", "new"):
            per = [results["curve"][f"{m:g}"][variant]["cpu_s"] / m for m in curve]
            ratio = per[-1] / per[0]
            print(f"  {variant:8s} " + "  ".join(f"{m:g} min: {p:5.2f}" for m, p in zip(curve, per))
                  + f"   longest / shortest {ratio:.2f}x (bar {BAR_LINEAR:g}x: {'met' if ratio <= BAR_LINEAR else 'NOT met'})")
            results["curve"][f"{variant}_cpu_per_minute"] = dict(zip([f"{m:g}" for m in curve], per))
    save(results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
