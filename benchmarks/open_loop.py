"""Odometry-only mode on logs the Freiburg bags do not cover: the short vs the long local map.

The radish bags chose nothing here, but the long local map of odometry-only runs
(``submap.keyframes_without_loops``: 50) was measured on them. This benchmark runs the SLAM-corrected
CARMEN logs of ``../shared/data/radish-corrected/`` (other buildings; keyframe scans only, 0.5-3 s
apart, and their ODOM lines are of unclear origin) with loop closures off, once with the short map
(5 keyframes, the baseline, same run) and once with the default, and scores both against the logs'
corrected poses: ATE after SE(2) alignment and the mean relative-pose error over 20 scans. Stamps are
not checked (some of these logs have no clock).

    .venv/bin/python benchmarks/open_loop.py [--logs aces,fhw,...] [--workers 2] [--json PATH]
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median, shared_data, write_json  # noqa: E402

LOGS = ("aces", "acapulco", "belgioioso", "csail", "edmonton", "fhw", "freiburg-101", "infinite-corridor",
        "orebro", "seattle")
SPAN = 20


def _run(job):
    path, keyframes = job
    from rsm_graph import se2
    from rsm_graph.io.scans import read_scans
    from rsm_graph.metrics import ate, rpe
    from rsm_graph.pipeline import load_config, run_pipeline

    ref = np.array([se2.from_pose2(s.log_pose) for s in read_scans(path, check_stamps=False)])
    cfg = load_config(overrides={"loop_closure": {"enabled": False}, "sensor": {"check_stamps": False},
                                 "submap": {"keyframes_without_loops": keyframes},
                                 "output": {"map": False, "png": False}})
    poses = run_pipeline(path, cfg, progress=False).poses
    return ate(poses, ref).rmse, rpe(poses, ref, SPAN).trans_mean


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", default=",".join(LOGS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", metavar="PATH", help="also write the rows to PATH")
    args = ap.parse_args()
    from rsm_graph.tracking.submap import SubmapConfig

    long = SubmapConfig().keyframes_without_loops
    folder = shared_data() / "radish-corrected"
    names = args.logs.split(",")
    jobs = [(str(folder / f"{n}-corrected.log.gz"), k) for n in names for k in (5, long)]
    with ProcessPoolExecutor(args.workers) as ex:
        out = list(ex.map(_run, jobs))
    print(f"loop closures off; error against the corrected poses; RPE over {SPAN} scans")
    print(f"{'log':18s} {'ATE m, 5 kf':>12s} {f'{long} kf':>8s} {'ratio':>6s}   {'RPE m, 5 kf':>12s} "
          f"{f'{long} kf':>8s} {'ratio':>6s}")
    ratios, rows = [], []
    for n, short, lng in zip(names, out[0::2], out[1::2]):
        ratios.append((lng[0] / short[0], lng[1] / short[1]))
        rows.append(dict(log=n, ate_short_m=short[0], ate_long_m=lng[0], rpe_short_m=short[1], rpe_long_m=lng[1]))
        print(f"{n:18s} {short[0]:12.3f} {lng[0]:8.3f} {ratios[-1][0]:6.2f}   {short[1]:12.4f} {lng[1]:8.4f} "
              f"{ratios[-1][1]:6.2f}")
    print(f"median ratio (long / short): ATE {median([r[0] for r in ratios]):.2f}, "
          f"RPE {median([r[1] for r in ratios]):.2f}; long map better on "
          f"{sum(r[0] < 1 for r in ratios)} / {len(ratios)} logs by ATE, {sum(r[1] < 1 for r in ratios)} by RPE")
    if args.json:
        write_json(args.json, "open_loop", {"rpe_span_scans": SPAN, "short_keyframes": 5, "long_keyframes": long,
                                            "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
