"""The pipeline on the raw Freiburg/Radish logs against the benchmark's ground-truth relations.

    .venv/bin/python benchmarks/radish.py            # all three logs, every variant (long: minutes)
    .venv/bin/python benchmarks/radish.py --quick    # mit-csail only: full pipeline and odometry-only
    .venv/bin/python benchmarks/radish.py --json benchmarks/results/radish.json   # also write the rows

For each log: raw odometry (baseline, same run), the full pipeline (configs/LOG.yaml: the defaults plus the
log's sensor facts), odometry-only mode (loop closures off), kernels none / Huber / Tukey, the edge policy
off, the scan matcher's EM mixture (matcher.kernel: em), and full / odometry-only without de-skewing (the per-log sweep time set to 0). Errors are the relation
metric of Kümmerle et al. 2009 (mean ± std of |translation| and |rotation| over all relations);
"x real" is the log's duration divided by the pipeline's CPU time (one process, one core; the wall time
is shown too and is larger when other jobs share the machine).
"torn N, max M m" counts keyframe intervals where the optimum departs from both the scan match and the
odometry (conflicting loop closures; report.json's torn_intervals).
Published numbers for comparison: Kümmerle et al. 2009 (scan matching) and Hess et al. 2016 (Cartographer).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from common import REPO, shared_data, write_json  # noqa: E402

PUBLISHED = {  # log: (raw odometry m, deg), Kümmerle scan matching m, Cartographer (m, deg)
    "aces": ((0.549, 2.2), 0.173, (0.0375, 0.373)),
    "fr079": ((6.50, 30.2), 0.258, (0.0452, 0.538)),
    "mit-csail": ((1.68, 5.1), 0.106, (0.0319, 0.369)),
}

VARIANTS = {
    "full": {},
    "odometry-only": {"loop_closure": {"enabled": False}},
    "kernel none": {"backend": {"kernel": "none"}},
    "kernel huber": {"backend": {"kernel": "huber"}},
    "kernel tukey": {"backend": {"kernel": "tukey"}},
    "edge policy off": {"edge_policy": {"enabled": False}},
    # the scan matcher's Gaussian + uniform mixture (EM responsibilities) instead of its robust kernel
    "matcher em": {"matcher": {"kernel": "em"}},
    # the per-log configs state the scanner's sweep time; these show what de-skewing contributes
    "full no-deskew": {"sensor": {"scan_duration": 0.0}},
    "odom-only no-deskew": {"loop_closure": {"enabled": False}, "sensor": {"scan_duration": 0.0}},
}


def raw_odometry(log: Path, config):
    from rsm_graph import se2
    from rsm_graph.io.scans import read_scans

    s = config.sensor
    stamps, poses = [], []
    for scan in read_scans(log, scan_topic=s.scan_topic, odom_topic=s.odom_topic):
        if scan.odom is not None:
            stamps.append(scan.stamp)
            poses.append(se2.compose(se2.from_pose2(scan.odom), se2.from_pose2(scan.laser_offset)))
    return np.array(stamps), np.array(poses)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="mit-csail only, full and odometry-only")
    ap.add_argument("--logs", default="aces,fr079,mit-csail")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma list of: {', '.join(VARIANTS)}")
    ap.add_argument("--beam-spacing", action="store_true",
                    help="also run the full pipeline with the beam spacing the log stores, on logs whose "
                         "per-log config (configs/LOG.yaml) overrides it")
    ap.add_argument("--json", metavar="PATH", help="also write every row (and the published figures) to PATH")
    args = ap.parse_args(argv)
    from rsm_graph.io.relations import read_relations
    from rsm_graph.metrics import relation_error
    from rsm_graph.pipeline import load_config, run_pipeline

    data = shared_data() / "radish"
    logs = ["mit-csail"] if args.quick else args.logs.split(",")
    variants = ["full", "odometry-only"] if args.quick else args.variants.split(",")
    header = (f"{'log':10s} {'variant':20s} {'trans m':>16s} {'rot deg':>14s} {'loops':>5s} {'wall s':>7s} "
              f"{'cpu s':>7s} {'x real':>6s}  vs bar")
    print(header)
    rows = []
    for name in logs:
        log = data / name / f"{name}.orig.bag"
        rel = read_relations(data / name / f"{name}.relations")
        per_log = REPO / "configs" / f"{name}.yaml"
        base = load_config(per_log if per_log.exists() else REPO / "configs" / "default.yaml")
        st, od = raw_odometry(log, base)
        e = relation_error(st, od, rel)
        (po, kum, carto) = PUBLISHED[name]
        print(f"{name:10s} {'raw odometry':20s} {e.trans_mean:7.4f} ± {e.trans_std:6.4f} {e.rot_mean_deg:6.3f} ± "
              f"{e.rot_std_deg:5.3f} {'':>5s} {'':>7s} {'':>7s} {'':>6s}  published {po[0]} m / {po[1]}°")
        rows.append(dict(log=name, variant="raw odometry", trans_mean_m=e.trans_mean, trans_std_m=e.trans_std,
                         rot_mean_deg=e.rot_mean_deg, rot_std_deg=e.rot_std_deg, relations_missing=e.n_missing))
        todo = [(v, VARIANTS[v]) for v in variants]
        if args.beam_spacing and base.sensor.beam_spacing_deg is not None:
            todo.append(("full, stored beams", {"sensor": {"beam_spacing_deg": None}}))
        for label, overrides in todo:
            cfg = load_config(per_log if per_log.exists() else REPO / "configs" / "default.yaml", overrides)
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_pipeline(log, cfg, progress=False)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            e = relation_error(res.stamps, res.poses, rel)
            dur = res.report.duration_s
            open_loop = label.startswith("odom")
            bar = kum if open_loop else carto[0]
            vs = f"{e.trans_mean / bar:5.2f}x {'Kümmerle SM' if open_loop else 'Cartographer'}"
            if not open_loop:
                vs += f", rot {e.rot_mean_deg / carto[1]:4.2f}x"
            torn = res.report.torn_intervals
            if torn:   # where conflicting loop closures made the trajectory jump (backend/consistency.py)
                vs += f"; torn {len(torn)}, max {max(t.translation_m for t in torn):.2f} m"
            print(f"{name:10s} {label:20s} {e.trans_mean:7.4f} ± {e.trans_std:6.4f} {e.rot_mean_deg:6.3f} ± "
                  f"{e.rot_std_deg:5.3f} {res.report.loop_closures.kept:5d} {wall:7.1f} {cpu:7.1f} {dur / cpu:6.1f}  {vs}"
                  f"{'' if e.n_missing == 0 else f'  ({e.n_missing} relations missing)'}", flush=True)
            rows.append(dict(log=name, variant=label, trans_mean_m=e.trans_mean, trans_std_m=e.trans_std,
                             rot_mean_deg=e.rot_mean_deg, rot_std_deg=e.rot_std_deg,
                             relations_missing=e.n_missing, loop_closures=res.report.loop_closures.kept,
                             wall_s=wall, cpu_s=cpu, duration_s=dur, torn=len(torn),
                             torn_max_m=max((t.translation_m for t in torn), default=0.0)))
    if args.json:
        published = {k: {"raw_odometry_m": po[0], "raw_odometry_deg": po[1], "kummerle_scan_matching_m": kum,
                         "cartographer_m": carto[0], "cartographer_deg": carto[1]}
                     for k, (po, kum, carto) in PUBLISHED.items()}
        write_json(args.json, "radish", {"rows": rows, "published": published})
    return 0


if __name__ == "__main__":
    sys.exit(main())
