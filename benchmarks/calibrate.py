"""Beam-spacing self-calibration (`rsm-graph calibrate`) on the three Freiburg bags.

For each log: the loop-closed reference run, then odometry-only runs over the spacing grid (±2 % in 0.5 %
steps, refined by ±0.25 % around the best), each run's drift over 300 s windows against the reference.
Prints the drift curve, the estimate, the drift at the stored spacing over the lowest (the baseline is
the stored spacing, measured in the same run) and the number of local minima of the curve.

mit-csail is the control: 361 beams over exactly 180°, so 0.5° is right by construction. For fr079 the
ground-truth relations prefer the stored 180°/(n−1) over 180°/n (benchmarks/beam_spacing.py). No ground
truth is used by the calibration itself.

    .venv/bin/python benchmarks/calibrate.py [--logs aces,fr079,mit-csail] [--workers 2] [--quick] [--json PATH]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, Timer, shared_data, write_json  # noqa: E402

KNOWN = {"mit-csail": 0.5}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", default="aces,fr079,mit-csail")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="mit-csail only, on a ±1 %% grid")
    ap.add_argument("--json", metavar="PATH", help="also write every log's drift curve and estimate to PATH")
    args = ap.parse_args()
    if args.quick:
        args.logs = "mit-csail"
    from rsm_graph.calibration import COARSE_SCALES, calibrate_beam_spacing, scale_grid
    from rsm_graph.pipeline import load_config

    data = shared_data() / "radish"
    rows = []
    for name in args.logs.split(","):
        cfg = load_config(REPO / "configs" / f"{name}.yaml")
        with Timer() as t:
            cal = calibrate_beam_spacing(data / name / f"{name}.orig.bag", cfg, workers=args.workers,
                                         coarse=scale_grid(1.0, 0.5) if args.quick else COARSE_SCALES,
                                         report=lambda line: print(f"[{name}] {line}", flush=True))
        rows.append((name, cal, t.seconds))
    print("\n| log | stored ° | estimate ° | known ° | drift stored / lowest (m) | ratio | local minima | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for name, cal, sec in rows:
        stored = next(p.drift_m for p in cal.points if abs(p.scale - 1.0) < 1e-9)
        lowest = min(p.drift_m for p in cal.points)
        known = KNOWN.get(name)
        print(f"| {name} | {cal.configured_deg:.5f} | {cal.estimate_deg:.5f}"
              f"{' (edge)' if cal.at_edge else ''} | {'' if known is None else f'{known:.5f}'} | "
              f"{stored:.3f} / {lowest:.3f} | {cal.drift_ratio:.2f}× | {len(cal.minima_deg)} | {sec:.0f} |")
    if args.json:
        write_json(args.json, "calibrate", {"logs": [
            dict(log=name, configured_deg=cal.configured_deg, estimate_deg=cal.estimate_deg, at_edge=cal.at_edge,
                 known_deg=KNOWN.get(name), drift_ratio=cal.drift_ratio, minima_deg=list(cal.minima_deg),
                 wall_s=sec, span_s=cal.span_s,
                 curve=[dataclasses.asdict(p) for p in cal.points])
            for name, cal, sec in rows]})
    return 0


if __name__ == "__main__":
    sys.exit(main())
