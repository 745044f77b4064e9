"""Robust kernels at the graph level (issue 5).

1. The M3500 table: Vertigo manhattan-olson + its ground truth, 1000 random + 20 groups of 10 local
   outliers (seeded), every method: ATE after SE(2) alignment, × the outlier-free L2 ATE, seconds
   (wall and CPU, pinned to one core), loop-closure precision / recall. Our method is timed over repeats
   (median); the others once. Speed ratios are against the fastest plain GTSAM kernel that stays within
   2 % of the outlier-free ATE in the same run.
2. ATE vs number of random outliers (0 … 2000) per kernel on M3500, CSAIL, intel and city10000, plotted.
3. The same study on a pipeline run's graph.g2o (`--pipeline-graph`, its own loop closures + injected).
4. (`--real`, issue 19) Every method on graphs with real or realistic wrong loop closures: M3500 + the
   classic mix, M3500 + the aliasing protocol, Bovisa04 / Bovisa06 as given (GPS truth of every tenth
   pose), intel and CSAIL + aliasing groups, the pipeline's own graph of the demo log + aliasing groups
   and random wrong loops, and M3500's odometry alone (no true loop closure) + aliasing groups. Per graph:
   ATE, seconds, ratio to the best method's ATE; per method: median ratio; and the issue's checks.

    .venv/bin/python benchmarks/kernels.py [--quick] [--out DIR] [--skip-gnc] [--pipeline-graph G] [--json P]
    .venv/bin/python benchmarks/kernels.py --real [--quick] [--gnc] [--out DIR] [--json P]

``--json P`` writes the results with the command line and commit (benchmarks/common.write_json) for
benchmarks/make_docs.py: ``{"m3500": …, "curves": …}`` for parts 1–3, ``{"real": …}`` for part 4.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median, shared_data, write_json  # noqa: E402

ALL = ["none", "huber", "cauchy", "tukey", "geman_mcclure", "welsch", "dcs", "gnc-tls", "gnc-gm", "screened",
       "screened-dcs"]
CURVE_KERNELS = ["none", "huber", "cauchy", "tukey", "geman_mcclure", "welsch", "dcs", "screened"]
QUICK_CURVE_KERNELS = ["none", "geman_mcclure", "dcs", "screened"]


def pin_one_core() -> str:
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[-1]})
    return f"pinned to core {cores[-1]}"


def timed_solve(graph, method, repeats: int):
    from rsm_graph.study.solve import solve

    walls, cpus, sol = [], [], None
    for _ in range(repeats):
        c0 = time.process_time()
        sol = solve(graph, method)
        cpus.append(time.process_time() - c0)
        walls.append(sol.seconds)
    return sol, median(walls), median(cpus)


def m3500_table(data: Path, methods, repeats: int) -> dict:
    from rsm_graph.io.g2o import read_graph
    from rsm_graph.study.compare import evaluate, method_constant
    from rsm_graph.study.ground_truth import common, read_ground_truth
    from rsm_graph.metrics import ate
    from rsm_graph.study.outliers import inject, parse_specs
    from rsm_graph.study.solve import parse_method

    pg = data / "posegraph" / "vertigo"
    graph = read_graph(pg / "manhattan-olson" / "manhattanOlson3500.g2o")
    truth = read_ground_truth(pg / "manhattan-groundtruth" / "manhattanOlson3500_nodes_groundTruth.dat")
    free, free_wall, free_cpu = timed_solve(graph, parse_method("none"), 3)
    free_ate = ate(*common(free.ids, free.poses, truth)).rmse
    c = inject(graph, parse_specs("random:1000,local-group:200", group_size=10), seed=0)
    is_out = c.is_outlier[~c.graph.odometry_mask()]
    print(f"\nM3500 (Olson, Vertigo copy): {len(free.ids)} poses, {len(graph.edges)} edges, "
          f"+{int(c.is_outlier.sum())} outliers (1000 random + 20 groups of 10 local, seed 0)")
    print(f"outlier-free L2: ATE {free_ate:.4f} m, {free_wall:.3f} s wall / {free_cpu:.3f} s CPU (median of 3)")
    print(f"{'method':<15} {'ATE m':>9} {'×free':>7} {'wall s':>8} {'CPU s':>8} {'iters':>6} {'prec':>6} "
          f"{'recall':>6}", flush=True)
    rows = []
    for name in methods:
        m = parse_method(name)
        reps = repeats if m.screened else 1
        sol, wall, cpu = timed_solve(c.graph, m, reps)
        r = evaluate(sol, truth, is_out, name, method_constant(m)).__dict__
        r.update(seconds=wall, cpu_seconds=cpu, repeats=reps, ratio_to_free=r["ate_m"] / free_ate)
        rows.append(r)
        prec = "-" if r["precision"] is None else f"{r['precision']:.3f}"
        rec = "-" if r["recall"] is None else f"{r['recall']:.3f}"
        it = "-" if r["iterations"] is None else str(r["iterations"])
        print(f"{name:<15} {r['ate_m']:>9.4f} {r['ratio_to_free']:>7.3f} {wall:>8.3f} {cpu:>8.3f} {it:>6} "
              f"{prec:>6} {rec:>6}", flush=True)
    good_plain = [r for r in rows if not r["kernel"].startswith(("screened", "gnc"))
                  and r["ratio_to_free"] <= 1.02]
    ours = [r for r in rows if r["kernel"] == "screened"]
    if good_plain and ours:
        base = min(good_plain, key=lambda r: r["cpu_seconds"])
        print(f"screened vs {base['kernel']} (fastest plain kernel within 2 %): "
              f"{base['cpu_seconds'] / ours[0]['cpu_seconds']:.1f}× less CPU time, ATE "
              f"{ours[0]['ate_m']:.4f} vs {base['ate_m']:.4f} m")
    return {"outlier_free": {"ate_m": free_ate, "seconds": free_wall, "cpu_seconds": free_cpu},
            "outliers": int(c.is_outlier.sum()), "kernels": rows}


def curve_graphs(data: Path):
    pg = data / "posegraph"
    return {
        "M3500": (pg / "vertigo/manhattan-olson/manhattanOlson3500.g2o",
                  pg / "vertigo/manhattan-groundtruth/manhattanOlson3500_nodes_groundTruth.dat"),
        "CSAIL": (pg / "sesync/CSAIL.g2o", None),
        "intel": (pg / "sesync/intel.g2o", None),
        "city10000": (pg / "sesync/city10000.g2o.gz", pg / "isam/groundtruth/city10000_groundtruth.txt"),
    }


def ate_curves(data: Path, levels, kernels, seed: int = 0) -> dict:
    from rsm_graph.io.g2o import read_graph
    from rsm_graph.study.compare import compare
    from rsm_graph.study.ground_truth import read_ground_truth
    from rsm_graph.study.outliers import parse_specs

    out = {}
    for name, (gpath, gt) in curve_graphs(data).items():
        graph = read_graph(gpath)
        truth = read_ground_truth(gt) if gt else None
        out[name] = {"ground_truth": str(gt) if gt else "outlier-free optimum", "levels": list(levels),
                     "ate": {k: [] for k in kernels}, "seconds": {k: [] for k in kernels}}
        for n in levels:
            specs = parse_specs(f"random:{n}") if n else []
            rep = compare(graph, kernels, truth=truth, specs=specs, seed=seed)
            out[name]["outlier_free_ate"] = rep["outlier_free"]["ate_m"]
            for r in rep["kernels"]:
                out[name]["ate"][r["kernel"]].append(r["ate_m"])
                out[name]["seconds"][r["kernel"]].append(r["seconds"])
            print(f"{name:<10} {n:>5} outliers: " + "  ".join(
                f"{r['kernel']} {r['ate_m']:.3f} m/{r['seconds']:.2f}s" for r in rep["kernels"]), flush=True)
    return out


def plot_curves(curves: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rsm_graph.atomic import atomic_write

    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.8), squeeze=False)
    for ax, (name, c) in zip(axes[0], curves.items()):
        for k, ys in c["ate"].items():
            ax.plot(c["levels"][:len(ys)], ys, marker="o", ms=3, label=k, lw=2.2 if k.startswith("screened") else 1)
        ax.axhline(c["outlier_free_ate"], color="k", ls="--", lw=0.8)
        ax.set_yscale("symlog", linthresh=1e-3)  # ATE against the outlier-free optimum can be exactly 0
        ax.set_ylim(bottom=0)
        ax.set_title(f"{name} (vs {'GT' if c['ground_truth'] != 'outlier-free optimum' else 'outlier-free opt.'})")
        ax.set_xlabel("random outliers")
        ax.set_ylabel("ATE (m)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def pipeline_study(graph_path: Path, n: int) -> dict:
    from rsm_graph.io.g2o import read_graph
    from rsm_graph.study.compare import compare, table
    from rsm_graph.study.outliers import parse_specs

    graph = read_graph(graph_path)
    rep = compare(graph, ["none", "huber", "tukey", "geman_mcclure", "dcs", "screened"],
                  specs=parse_specs(f"random:{n},local-group:{n // 5}"), seed=0)
    print("\n" + table(rep))
    return rep


REAL_METHODS = ["none", "huber", "cauchy", "tukey", "geman_mcclure", "dcs", "gnc-tls-auto", "screened", "verified"]
QUICK_REAL_METHODS = ["none", "cauchy", "dcs", "gnc-tls-auto", "screened", "verified"]  # --gnc: the fixed-threshold GNCs
OURS = "verified"


def _odometry_only(graph):
    from rsm_graph.graph import PoseGraph as PoseGraph2D

    return PoseGraph2D(nodes={}, edges=tuple(e for e, o in zip(graph.edges, graph.odometry_mask()) if o),
                       source=graph.source + " (odometry only)")


def _demo_graph(out: Path) -> Path:
    """graph.g2o of `rsm-graph run` on the demo log, made once in the output folder."""
    g = out / "demo_run" / "graph.g2o"
    if not g.exists():
        from rsm_graph.pipeline import load_config, run_pipeline, write_outputs

        print("running the pipeline on data/demo.clf.gz for its graph ...", flush=True)
        write_outputs(run_pipeline(str(Path(__file__).resolve().parents[1] / "data" / "demo.clf.gz"),
                                   load_config(None), progress=False), out / "demo_run")
    return g


def real_cases(data: Path, out: Path, quick: bool):
    """(name, graph, truth or None, outlier specs, note) of the issue-19 table."""
    from rsm_graph.io.g2o import read_graph
    from rsm_graph.study.ground_truth import read_ground_truth, remap_ids
    from rsm_graph.study.outliers import parse_specs

    pg = data / "posegraph"
    m3500 = read_graph(pg / "vertigo/manhattan-olson/manhattanOlson3500.g2o")
    m_gt = read_ground_truth(pg / "vertigo/manhattan-groundtruth/manhattanOlson3500_nodes_groundTruth.dat")
    yield "M3500+mix", m3500, m_gt, parse_specs("random:1000,local-group:200", group_size=10), "GT"
    yield "M3500+alias", m3500, m_gt, parse_specs("aliasing:200", group_size=10), "GT"
    for b in ("Bovisa04", "Bovisa06"):
        g = read_graph(pg / f"rrr-bovisa/{b}_odometry_bow_tr.g2o")
        gt = remap_ids(read_ground_truth(pg / f"rrr-bovisa/{b}_GT_GPS.g2o"), 10)
        yield b, g, gt, [], "GPS, every 10th"
    yield "intel+alias", read_graph(pg / "sesync/intel.g2o"), None, parse_specs("aliasing:100"), "free opt."
    yield "CSAIL+alias", read_graph(pg / "sesync/CSAIL.g2o"), None, parse_specs("aliasing:50"), "free opt."
    yield ("demo+alias", read_graph(_demo_graph(out)), None, parse_specs("aliasing:30,random:30", group_size=5),
           "free opt.")
    yield "M3500-odo+alias", _odometry_only(m3500), m_gt, parse_specs("aliasing:200", group_size=10), "GT"


def real_table(data: Path, out: Path, methods, quick: bool) -> dict:
    from rsm_graph.study.compare import compare

    rows = {}
    for name, graph, truth, specs, note in real_cases(data, out, quick):
        rep = compare(graph, methods, truth=truth, specs=specs, seed=0)
        ate_ = {r["kernel"]: r["ate_m"] for r in rep["kernels"]}
        sec = {r["kernel"]: r["seconds"] for r in rep["kernels"]}
        best = min(ate_.values())
        ref = rep.get("outlier_free", rep.get("odometry_only"))
        if name.startswith("M3500-odo"):
            from rsm_graph.metrics import ate
            from rsm_graph.study.ground_truth import common
            from rsm_graph.study.init import spanning_tree_poses

            ids, p0 = spanning_tree_poses(graph)
            ref = {"ate_m": ate(*common(ids, p0, truth)).rmse, "what": "odometry alone"}
        rows[name] = {"ate": ate_, "seconds": sec, "best": best, "ratio": {k: v / best for k, v in ate_.items()},
                      "truth": note, "reference_ate_m": ref["ate_m"] if ref else None,
                      "scored": rep.get("scored"), "injected": rep["outliers"]["count"],
                      "accepted": {r["kernel"]: r["accepted"] for r in rep["kernels"]}}
        print(f"{name:<16} " + "  ".join(f"{k} {ate_[k]:.3f}/{sec[k]:.1f}s" for k in methods), flush=True)
    return rows


def print_real(rows: dict, methods) -> dict:
    names = list(rows)
    w = 12
    print("\nATE (m) per graph and method; [ratio to the best method on that graph]; seconds below")
    print(f"{'graph':<16} {'ref ATE':>8} " + " ".join(f"{m[:w]:>{w}}" for m in methods))
    for n in names:
        r = rows[n]
        ref = "-" if r["reference_ate_m"] is None else f"{r['reference_ate_m']:.3f}"
        print(f"{n:<16} {ref:>8} " + " ".join(f"{r['ate'][m]:>6.3f}[{r['ratio'][m]:>4.2f}]".rjust(w) for m in methods))
        print(f"{'  seconds':<16} {'':>8} " + " ".join(f"{r['seconds'][m]:>{w}.2f}" for m in methods))
    med = {m: median([rows[n]["ratio"][m] for n in names]) for m in methods}
    print(f"{'median ratio':<16} {'':>8} " + " ".join(f"{med[m]:>{w}.3f}" for m in methods))
    checks = {}
    if OURS in methods:
        worst = max(names, key=lambda n: rows[n]["ratio"][OURS])
        checks["ours_within_1.1_of_best_everywhere"] = {
            "ok": all(rows[n]["ratio"][OURS] <= 1.1 for n in names),
            "worst": worst, "worst_ratio": rows[worst]["ratio"][OURS]}
        checks["ours_best_median_ratio"] = {"ok": med[OURS] <= min(med.values()), "ours": med[OURS],
                                            "best": min(med, key=med.get), "best_median": min(med.values())}
        speed = {}
        for n in names:
            good = [m for m in methods if m != OURS and rows[n]["ratio"][m] <= 1.1]
            if good:
                fast = min(good, key=lambda m: rows[n]["seconds"][m])
                speed[n] = {"fastest_good": fast, "ratio": rows[n]["seconds"][OURS] / rows[n]["seconds"][fast]}
        checks["ours_no_slower_than_2x_fastest_good"] = {
            "ok": all(v["ratio"] <= 2 for v in speed.values()), "per_graph": speed}
        mix = rows.get("M3500+mix")
        if mix:
            checks["m3500_mix_within_1.02_of_outlier_free"] = {
                "ok": mix["ate"][OURS] <= 1.02 * mix["reference_ate_m"],
                "ratio": mix["ate"][OURS] / mix["reference_ate_m"]}
        odo = rows.get("M3500-odo+alias")
        if odo:
            checks["no_true_loops_within_1.1_of_odometry"] = {
                "ok": odo["ate"][OURS] <= 1.1 * odo["reference_ate_m"],
                "ratio": odo["ate"][OURS] / odo["reference_ate_m"]}
        print("\nchecks (issue 19), our method = " + OURS)
        for k, v in checks.items():
            detail = {a: b for a, b in v.items() if a not in ("ok", "per_graph")}
            print(f"  {'PASS' if v['ok'] else 'FAIL'} {k}: {detail}")
        for n, v in checks["ours_no_slower_than_2x_fastest_good"]["per_graph"].items():
            print(f"      {n}: {v['ratio']:.2f}x the time of {v['fastest_good']}")
    return {"median_ratio": med, "checks": checks}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer kernels and outlier levels (part 4: GNC only with its automatic threshold)")
    ap.add_argument("--skip-gnc", action="store_true", help="leave GNC out of the M3500 table (minutes each)")
    ap.add_argument("--no-curves", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--levels", help="comma-separated outlier counts for the curves")
    ap.add_argument("--curve-kernels", help="comma-separated methods for the curves")
    ap.add_argument("--no-table", action="store_true", help="skip the M3500 table")
    ap.add_argument("--out", default="kernels_results", help="folder for kernels.json and the plots")
    ap.add_argument("--pipeline-graph", help="graph.g2o of an `rsm-graph run` for part 3")
    ap.add_argument("--real", action="store_true", help="only part 4: the real-wrong-loop-closure table")
    ap.add_argument("--gnc", action="store_true", help="part 4: add gnc-tls and gnc-gm (slow)")
    ap.add_argument("--json", help="also write the results with command and commit here (for make_docs.py)")
    args = ap.parse_args()
    data = shared_data()
    print(pin_one_core())
    import rsm_graph.study.solve  # noqa: F401  (imports outside the timings)

    if args.real:
        from rsm_graph.atomic import write_text

        out = Path(args.out)
        methods = REAL_METHODS + (["gnc-tls", "gnc-gm"] if args.gnc else [])
        if args.quick:
            methods = list(QUICK_REAL_METHODS)
        rows = real_table(data, out, methods, args.quick)
        summary = print_real(rows, methods)
        real = {"methods": methods, "graphs": rows, **summary}
        write_text(out / "kernels_real.json", json.dumps(real, indent=1, default=float) + "\n")
        print(f"results: {out / 'kernels_real.json'}")
        if args.json:
            write_json(args.json, "kernels", {"real": real})
        return 0

    methods = [m for m in ALL if not ((args.quick or args.skip_gnc) and m.startswith("gnc"))]
    result = {} if args.no_table else {"m3500": m3500_table(data, methods, 3 if args.quick else args.repeats)}
    out = Path(args.out)
    from rsm_graph.atomic import write_text

    if not args.no_curves:
        levels = [0, 500, 2000] if args.quick else [0, 250, 500, 1000, 1500, 2000]
        kernels = QUICK_CURVE_KERNELS if args.quick else CURVE_KERNELS
        if args.levels:
            levels = [int(v) for v in args.levels.split(",")]
        if args.curve_kernels:
            kernels = args.curve_kernels.split(",")
        print("\nATE vs random outliers:")
        result["curves"] = ate_curves(data, levels, kernels)
        plot_curves(result["curves"], out / "ate_vs_outliers.png")
        print(f"plot: {out / 'ate_vs_outliers.png'}")
    if args.pipeline_graph and Path(args.pipeline_graph).exists():
        result["pipeline"] = pipeline_study(Path(args.pipeline_graph), 100)
    write_text(out / "kernels.json", json.dumps(result, indent=1, default=float) + "\n")
    print(f"results: {out / 'kernels.json'}")
    if args.json:
        write_json(args.json, "kernels", result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
