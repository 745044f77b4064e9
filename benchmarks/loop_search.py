"""Loop-closure search: the coarse-to-fine correlative search (baseline) against branch and bound over
grids kept per loop target, in the same run, on the three Freiburg bags; and 1 against 2 workers.

    .venv/bin/python benchmarks/loop_search.py            # aces, fr079, mit-csail; workers on mit-csail
    .venv/bin/python benchmarks/loop_search.py --quick    # mit-csail only, one repeat
    .venv/bin/python benchmarks/loop_search.py --json benchmarks/results/loop_search.json

First both searches on simulated scan pairs (CPU per search), then the workers part (below), then for
each bag and search the whole pipeline runs (configs/LOG.yaml, one worker) ``--repeats`` times; the
table shows the medians of the loop-closure stage's wall and CPU time (this process), the whole run's CPU
time, the searches' count, and the relation error of Kümmerle et al. 2009 (accuracy must not suffer).
The workers part runs the pipeline with branch and bound and 1 then 2 workers on one bag: median wall and
CPU (this process plus its helpers), and whether trajectory, keyframes and loop closures are identical bit
for bit. On a shared machine wall times depend on the other jobs: CPU times are the steadier figures.
"""
from __future__ import annotations

import argparse
import dataclasses
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from common import REPO, median, shared_data, write_json  # noqa: E402

SEARCHES = ("coarse_to_fine", "branch_bound")


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(log: Path, config):
    """(RunResult, wall s, CPU s of this process and its finished helpers)."""
    from rsm_graph.pipeline import run_pipeline

    t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
    res = run_pipeline(log, config, progress=False)
    return res, time.perf_counter() - t0, time.process_time() - c0 + _children_cpu() - k0


def same_output(a, b) -> bool:
    return bool(np.array_equal(a.poses, b.poses) and np.array_equal(a.keyframe_poses, b.keyframe_poses)
                and a.loop_closures == b.loop_closures and np.array_equal(a.stamps, b.stamps))


def scenes_part(repeats: int) -> list[dict]:
    """Both searches on simulated scan pairs (room, warehouse, corridor) from a guess 1 m and 8° off: median
    CPU per search (branch and bound without building its grids, which a target searched again reuses,
    and the grids' own build) and each one's distance to the true position."""
    from rsm_graph import se2
    from rsm_graph.frontend.branch_bound import SearchGrids, branch_bound_search
    from rsm_graph.frontend.correlative import correlative_search
    from rsm_graph.sim.scenes import scene_pair

    out = []
    print(f"{'scene':10s} {'window m':>8s} {'c2f ms':>7s} {'b&b ms':>7s} {'grids ms':>8s} {'c2f err m':>9s} "
          f"{'b&b err m':>9s}")
    for kind in ("room", "warehouse", "corridor"):
        pair = scene_pair(kind, 1, 0.0)
        centre = se2.compose(pair.true_pose, [0.6, -0.8, np.deg2rad(8)])
        for window in (1.5, 4.0):
            old, new, grid = [], [], []
            for _ in range(repeats):
                c0 = time.process_time()
                r_old = correlative_search(pair.source, pair.target, centre, window, np.radians(20), 0.05)
                c1 = time.process_time()
                g = SearchGrids(pair.target, 0.05)
                c2 = time.process_time()
                r_new = branch_bound_search(pair.source, g, centre, window, np.radians(20))
                c3 = time.process_time()
                old.append(c1 - c0)
                grid.append(c2 - c1)
                new.append(c3 - c2)
            err = [float(np.hypot(*(r.pose[:2] - pair.true_pose[:2]))) for r in (r_old, r_new)]
            row = dict(scene=kind, window_m=window, coarse_to_fine_ms=1e3 * median(old),
                       branch_bound_ms=1e3 * median(new), grids_ms=1e3 * median(grid),
                       coarse_to_fine_err_m=err[0], branch_bound_err_m=err[1])
            out.append(row)
            print(f"{kind:10s} {window:8.1f} {row['coarse_to_fine_ms']:7.1f} {row['branch_bound_ms']:7.1f} "
                  f"{row['grids_ms']:8.1f} {err[0]:9.3f} {err[1]:9.3f}", flush=True)
    return out


def workers_part(args, data, repeats, config, workers: dict) -> None:
    """1 against 2 workers on one bag: median wall and CPU, and whether the outputs are identical."""
    name = args.workers_log
    log = data / name / f"{name}.orig.bag"
    by_workers = {}
    for w in (1, 2):
        runs = [run_once(log, config(name, workers=w)) for _ in range(repeats)]
        by_workers[w] = dict(workers=w, wall_s=median([x for _, x, _ in runs]), cpu_s=median([c for _, _, c in runs]),
                             loop_wall_s=median([r.report.timings_s["loop_closure"] for r, _, _ in runs]),
                             result=runs[0][0], all_same=all(same_output(runs[0][0], r) for r, _, _ in runs))
        b = by_workers[w]
        print(f"{name:10s} workers {w}: wall {b['wall_s']:.1f} s, cpu {b['cpu_s']:.1f} s, loop-closure wall "
              f"{b['loop_wall_s']:.1f} s", flush=True)
    same = same_output(by_workers[1]["result"], by_workers[2]["result"])
    speedup = by_workers[1]["wall_s"] / by_workers[2]["wall_s"]
    print(f"{name:10s} 2 workers: {speedup:.2f}x faster wall than 1 (bar 1.6x: {'met' if speedup >= 1.6 else 'NOT met'}); "
          f"outputs identical: {same}")
    workers.update(log=name, speedup_wall=speedup, identical=same,
                   runs=[{k: v for k, v in b.items() if k != "result"} for b in by_workers.values()])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="mit-csail only, one repeat")
    ap.add_argument("--logs", default="aces,fr079,mit-csail")
    ap.add_argument("--repeats", type=int, default=3, help="runs per bag and search (medians are shown)")
    ap.add_argument("--workers-log", default="mit-csail", help="the bag of the 1-vs-2-workers comparison")
    ap.add_argument("--parts", default="scenes,workers,bags", help="comma list of: scenes, workers, bags")
    ap.add_argument("--searches", default=",".join(SEARCHES), help=f"comma list of: {', '.join(SEARCHES)}")
    ap.add_argument("--json", metavar="PATH", help="also write the rows to PATH (rewritten after every row)")
    args = ap.parse_args(argv)
    from rsm_graph.io.relations import read_relations
    from rsm_graph.metrics import relation_error
    from rsm_graph.pipeline import load_config

    data = shared_data() / "radish"
    logs = ["mit-csail"] if args.quick else args.logs.split(",")
    repeats = 1 if args.quick else max(1, args.repeats)

    def config(name, **changes):
        per_log = REPO / "configs" / f"{name}.yaml"
        cfg = load_config(per_log if per_log.exists() else REPO / "configs" / "default.yaml")
        lc = dataclasses.replace(cfg.loop_closure, search=changes.pop("search", cfg.loop_closure.search))
        return dataclasses.replace(cfg, loop_closure=lc, **changes)

    rows, ratios, workers, scenes = [], {}, {}, []
    parts = args.parts.split(",")

    def save():
        if args.json:
            write_json(args.json, "loop_search", {"scenes": scenes, "rows": rows, "ratios": ratios, "workers": workers})

    if "scenes" in parts:
        scenes.extend(scenes_part(max(3, repeats)))
        save()
    if "workers" in parts:
        workers_part(args, data, repeats, config, workers)
        save()
    if "bags" not in parts:
        return 0
    print(f"{'log':10s} {'search':15s} {'loop wall s':>11s} {'loop cpu s':>10s} {'run cpu s':>9s} {'tried':>5s} "
          f"{'loops':>5s} {'trans m':>8s} {'rot deg':>7s}")
    for name in logs:
        log = data / name / f"{name}.orig.bag"
        rel = read_relations(data / name / f"{name}.relations")
        per = {}
        for search in args.searches.split(","):
            runs = [run_once(log, config(name, search=search, workers=1)) for _ in range(repeats)]
            res = runs[0][0]
            e = relation_error(res.stamps, res.poses, rel)
            t = [r.report.timings_s for r, _, _ in runs]
            tc = [r.report.cpu_s for r, _, _ in runs]
            row = dict(log=name, search=search, repeats=repeats,
                       loop_wall_s=median([x["loop_closure"] for x in t]),
                       loop_cpu_s=median([x["loop_closure"] for x in tc]),
                       run_wall_s=median([w for _, w, _ in runs]), run_cpu_s=median([c for _, _, c in runs]),
                       tried=res.report.loop_closures.tried, loops=res.report.loop_closures.kept,
                       trans_mean_m=e.trans_mean, rot_mean_deg=e.rot_mean_deg, duration_s=res.report.duration_s)
            rows.append(row)
            per[search] = row
            save()
            print(f"{name:10s} {search:15s} {row['loop_wall_s']:11.2f} {row['loop_cpu_s']:10.2f} "
                  f"{row['run_cpu_s']:9.1f} {row['tried']:5d} {row['loops']:5d} {e.trans_mean:8.4f} "
                  f"{e.rot_mean_deg:7.3f}", flush=True)
        if len(per) < 2:
            continue
        old, new = per["coarse_to_fine"], per["branch_bound"]
        ratios[name] = dict(loop_cpu=new["loop_cpu_s"] / old["loop_cpu_s"],
                            loop_wall=new["loop_wall_s"] / old["loop_wall_s"])
        print(f"{name:10s} branch_bound / coarse_to_fine: loop CPU {ratios[name]['loop_cpu']:.2f}x, "
              f"loop wall {ratios[name]['loop_wall']:.2f}x", flush=True)
        save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
