"""Robust default vs plain pipeline (L2, no edge policy) on simulated warehouse logs, over several seeds.

For each seed: simulate the warehouse route (timed: scans per second of the simulator), run the pipeline
with the default config and with the baseline overrides (in two processes), and score both against the
ground truth (ATE rmse after SE(2) alignment, relation error) plus the front end's dynamic-point
precision / recall against the mover labels. Prints one row per seed and the medians, with the ratio
ATE(L2) / ATE(robust) measured in the same run.

    .venv/bin/python benchmarks/demo.py            # seeds 1-5, the whole 223 s route
    .venv/bin/python benchmarks/demo.py --quick    # seeds 1-2, the first 60 s
    .venv/bin/python benchmarks/demo.py --ablation --json benchmarks/results/demo.json
"""
from __future__ import annotations

import argparse
import multiprocessing
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, median, write_json  # noqa: E402

sys.path.insert(0, str(REPO))

#: with --ablation: each part of the plain baseline on its own, to see which one costs the accuracy
ABLATION = {"ate_matcher_l2": {"matcher": {"kernel": "l2", "final_kernel": "none"}},
            "ate_backend_none": {"backend": {"kernel": "none"}},
            "ate_policy_off": {"edge_policy": {"enabled": False}}}


def one_seed(seed: int, duration: float | None, workdir: Path, pool, ablation: bool) -> dict:
    from dataclasses import replace

    from rsm_graph.io.relations import read_relations
    from rsm_graph.io.scans import read_scans
    from rsm_graph.io.tum import read_tum
    from rsm_graph.pipeline import load_config
    from rsm_graph.sim.evaluate import BASELINE_OVERRIDES, dynamic_detection, run_trajectory, score_trajectory
    from rsm_graph.sim.simulate import SimConfig, generate, write_log
    from rsm_graph.sim.world import load_world

    t0 = time.perf_counter()
    log = generate(load_world("warehouse"), replace(SimConfig(), duration=duration), seed)
    sim_s = time.perf_counter() - t0
    paths = write_log(log, workdir, f"seed{seed}")
    config = str(REPO / "configs" / "default.yaml")
    robust = pool.submit(run_trajectory, str(paths["log"]), config, None)
    plain = pool.submit(run_trajectory, str(paths["log"]), config, BASELINE_OVERRIDES)
    parts = {k: pool.submit(run_trajectory, str(paths["log"]), config, v) for k, v in ABLATION.items()} \
        if ablation else {}
    gt_stamps, gt = read_tum(paths["gt"])
    rel = read_relations(paths["relations"])
    rs, rp, rrep = robust.result()
    ps, pp, _ = plain.result()
    det, _ = dynamic_detection(list(read_scans(paths["log"])), rp, log.on_mover, load_config(config).matcher)
    r = score_trajectory(rs, rp, gt_stamps, gt, rel)
    p = score_trajectory(ps, pp, gt_stamps, gt, rel)
    row = dict(seed=seed, scans=len(log.stamps), sim_scans_per_s=len(log.stamps) / sim_s,
               pipeline_s=rrep.timings_s["total"], ate_robust=r["ate_rmse_m"], ate_l2=p["ate_rmse_m"],
               ratio=p["ate_rmse_m"] / r["ate_rmse_m"], rel_robust=r["rel_trans_m"], rel_l2=p["rel_trans_m"],
               precision=det.precision, recall=det.recall)
    for k, fut in parts.items():
        stamps_k, poses_k, _ = fut.result()
        row[k] = score_trajectory(stamps_k, poses_k, gt_stamps, gt, rel)["ate_rmse_m"]
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds, first 60 s of the route")
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5, quick 2)")
    ap.add_argument("--ablation", action="store_true",
                    help="also run each change of the baseline alone (matcher L2, back-end kernel none, no edge policy)")
    ap.add_argument("--json", metavar="PATH", help="also write the rows and medians to PATH")
    args = ap.parse_args()
    n = args.seeds or (2 if args.quick else 5)
    duration = 60.0 if args.quick else None
    rows = []
    cols = ("seed", "scans", "sim_scans_per_s", "pipeline_s", "ate_robust", "ate_l2", "ratio", "rel_robust",
            "rel_l2", "precision", "recall") + (tuple(ABLATION) if args.ablation else ())
    print(" ".join(f"{c:>16s}" for c in cols))
    with tempfile.TemporaryDirectory() as tmp, \
            ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        for seed in range(1, n + 1):
            row = one_seed(seed, duration, Path(tmp), pool, args.ablation)
            rows.append(row)
            print(" ".join(f"{row[c]:16.4f}" if isinstance(row[c], float) else f"{row[c]:16d}" for c in cols),
                  flush=True)
    med = {c: median([r[c] for r in rows]) for c in cols[1:]}
    print(" ".join([f"{'median':>16s}"] + [f"{med[c]:16.4f}" for c in cols[1:]]))
    print(f"\nmedian ATE rmse: robust {med['ate_robust']:.4f} m, L2 without edge policy {med['ate_l2']:.4f} m; "
          f"median ratio L2/robust {med['ratio']:.1f}x (min {min(r['ratio'] for r in rows):.1f}x); "
          f"simulator {med['sim_scans_per_s']:.0f} scans/s")
    if args.ablation:
        print("median ATE rmse with one change alone: " + ", ".join(f"{k[4:]} {med[k]:.4f} m" for k in ABLATION))
    if args.json:
        write_json(args.json, "demo", {"duration_s": duration, "rows": rows, "median": med,
                                       "min_ratio": min(r["ratio"] for r in rows)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
