"""Moving objects end to end: dynamic-point labels, map ghosts and missed walls, ATE; before and after.

Cases: warehouse seeds 1-5 (seed 1 is the embedded demo's world and seed) and the office world, whose
group leaves a meeting room and walks ahead of the robot down the corridor (the office crowd case).
Each case is simulated twice from the same seed: with movers (the log the pipeline runs on, with the
simulator's per-beam mover labels) and without (the static world, for the map reference).

For every case and configuration variant, in the same run:

* labels: precision / recall of the per-beam dynamic labels against the simulator's mover labels.
  "before" is what the front end flagged until now (``MatchResult.dynamic`` replayed on every 5th scan
  with the persistence prior, :func:`rsm_graph.sim.evaluate.dynamic_detection`); "after" is the
  pipeline's labels (``RunResult.labels``, what labels.npz holds) on every valid beam;
* map: the run's map (its keyframe scans at the optimised poses, aligned to the ground truth by the
  trajectory's SE(2) alignment) against the reference map of the static world's scans at the
  ground-truth poses of the same keyframes. Ghost cells: occupied in the run's map, free in the
  reference; missed walls: occupied in the reference, not occupied in the run's map. "before" maps
  every return in accumulated log-odds; "labels" the static returns in accumulated log-odds (the map
  until the change rule); "after" the run's map as written (the default: static returns and the change
  rule, dynamics.clear_views); "oracle" the same with exactly the beams the simulator labels as on a
  moving body excluded (the floor of label-based exclusion: a parked cart, a pallet before it is
  relocated or a door at rest are in the log but not in the static world; only the change rule removes
  them, and only once the log shows their place free). "Mover ghosts" are the
  ghosts that are not such bodies at rest: cells that the log's own scans at the true poses, without the
  simulator's mover beams, do not show occupied either (trails of moving bodies, misplaced cells);
* ATE rmse (after SE(2) alignment) of the run and of the wheel odometry.

In the first 60 s of the warehouse no body at rest leaves while the robot can see its place (the pallets
are moved at 120-150 s, the standing group leaves at 120 s), so there the ghosts are nearly all bodies at
rest and only the whole routes show what the change rule clears.

Variants (``--variants``): ``default``; ``prior`` (dynamics.prior_weights: the online persistence prior in
the matcher); ``em`` (matcher.kernel: em); ``trim`` (matcher.keep_ratio: 0.8).

    .venv/bin/python benchmarks/dynamic.py                    # 60 s of each route, every variant
    .venv/bin/python benchmarks/dynamic.py --duration 0       # the whole routes (pallets moved, the
                                                              # forklift and the standing group leave)
    .venv/bin/python benchmarks/dynamic.py --variants default --seeds 1,2 --json out.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, median  # noqa: E402

sys.path.insert(0, str(REPO))

VARIANTS = {"default": {}, "prior": {"dynamics": {"prior_weights": True}},
            "em": {"matcher": {"kernel": "em"}}, "trim": {"matcher": {"keep_ratio": 0.8}}}


def map_scores(grid, ref, tolerance: int = 1, logged=None) -> tuple[int, int, int]:
    """(ghost cells, mover ghost cells, missed-wall cells) of ``grid`` against the reference grid ``ref``,
    cell by cell through world coordinates (the grids have their own extents). A wall drawn one cell off
    is neither: a ghost is an occupied cell whose reference cell is free and has no occupied reference cell
    within ``tolerance`` cells; a missed wall is an occupied reference cell with no occupied cell of
    ``grid`` within ``tolerance`` cells. A mover ghost is a ghost that the ``logged`` grid (the log's own
    scans at the true poses without the beams on moving bodies) does not have occupied within
    ``tolerance`` either: not a body at rest while seen, but a trail of a moving one or a misplaced cell."""
    from scipy.ndimage import binary_dilation

    def lookup(g, xy, t):
        rc = g.world_to_cell(xy)
        h, w = g.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        out = np.full(len(xy), -1, np.int8)
        out[inside] = t[rc[inside, 0], rc[inside, 1]]
        return out

    def near_occupied(g):
        t = g.trinary()
        return np.where(binary_dilation(t == 1, iterations=tolerance) if tolerance else t == 1, 1, t)

    def centres(g, mask):
        r, c = np.nonzero(mask)
        return np.column_stack([g.origin[0] + (c + 0.5) * g.resolution, g.origin[1] + (r + 0.5) * g.resolution])

    occ = centres(grid, grid.trinary() == 1)
    ghost = lookup(ref, occ, near_occupied(ref)) == 0
    mover = ghost if logged is None else ghost & (lookup(logged, occ, near_occupied(logged)) != 1)
    walls = centres(ref, ref.trinary() == 1)
    missed = int(np.count_nonzero(lookup(grid, walls, near_occupied(grid)) != 1))
    return int(np.count_nonzero(ghost)), int(np.count_nonzero(mover)), missed


def run_case(name, world, seed, duration, variants) -> list[dict]:
    from rsm_graph import se2
    from rsm_graph.io.clearing import grid_options
    from rsm_graph.io.occupancy import build_grid
    from rsm_graph.metrics import align_se2, ate
    from rsm_graph.pipeline import load_config, run_scans
    from rsm_graph.sim.evaluate import detection_scores, dynamic_detection
    from rsm_graph.sim.simulate import SimConfig, generate, to_scans
    from rsm_graph.sim.world import load_world

    w = load_world(world)
    cfg = replace(SimConfig(), duration=duration or None)
    log = generate(w, cfg, seed)
    static = generate(w, replace(cfg, movers=False), seed)
    scans, static_scans = to_scans(log), to_scans(static)
    gt = log.laser_truth()
    odom_laser = se2.compose(log.odom, log.lidar.offset_pose())
    ate_odom = ate(odom_laser, gt).rmse
    truth = np.concatenate([lb[s.valid] for lb, s in zip(log.on_mover, scans)])
    rows = []
    for variant in variants:
        # the labels (off by default) are what this benchmark measures: on in every variant
        config = load_config(None, {**VARIANTS[variant], "dynamics": {"labels": True,
                                                                       **VARIANTS[variant].get("dynamics", {})}})
        t0 = time.perf_counter()
        res = run_scans(scans, config)
        seconds = time.perf_counter() - t0
        before, _ = dynamic_detection(scans, res.poses, log.on_mover, config.matcher)
        after = detection_scores(np.concatenate([d[s.valid] for d, s in zip(res.labels, scans)]), truth)
        a = ate(res.poses, gt)
        T = align_se2(res.poses, gt)
        kf = res.keyframe_indices
        kposes = se2.compose(T, res.keyframe_poses)
        kscans = [scans[i] for i in kf]
        ref = build_grid(gt[kf], [static_scans[i] for i in kf], frame="laser")
        logged = build_grid(gt[kf], kscans, frame="laser", hit_masks=[~log.on_mover[i] for i in kf])
        rule = grid_options(config, 0.05)
        all_map = build_grid(kposes, kscans, frame="laser")
        label_map = build_grid(kposes, kscans, frame="laser", hit_masks=[~res.labels[i] for i in kf])
        static_map = build_grid(kposes, kscans, frame="laser", hit_masks=[~res.labels[i] for i in kf], **rule)
        oracle_map = build_grid(kposes, kscans, frame="laser", hit_masks=[~log.on_mover[i] for i in kf], **rule)
        g0, v0, m0 = map_scores(all_map, ref, logged=logged)
        gl, _vl, ml = map_scores(label_map, ref, logged=logged)
        g1, v1, m1 = map_scores(static_map, ref, logged=logged)
        g2, v2, m2 = map_scores(oracle_map, ref, logged=logged)
        rows.append(dict(case=name, variant=variant, scans=len(scans), seconds=round(seconds, 1),
                         label_s=res.report.timings_s.get("labels", 0.0),
                         p_before=before.precision, r_before=before.recall,
                         p_after=after.precision, r_after=after.recall,
                         ghosts_before=g0, ghosts_labels=gl, ghosts_after=g1, ghosts_oracle=g2, movers_before=v0, movers_after=v1,
                         movers_oracle=v2, missed_before=m0, missed_labels=ml, missed_after=m1, missed_oracle=m2,
                         ate=a.rmse, ate_odom=ate_odom))
        print(_line(rows[-1]), flush=True)
    return rows


COLS = ("case", "variant", "scans", "seconds", "p_before", "r_before", "p_after", "r_after", "ghosts_before",
        "ghosts_labels", "ghosts_after", "ghosts_oracle", "movers_before", "movers_after", "movers_oracle",
        "missed_before", "missed_labels", "missed_after", "missed_oracle", "ate", "ate_odom")


def _line(row) -> str:
    out = []
    for c in COLS:
        v = row[c]
        out.append(f"{v:>13.3f}" if isinstance(v, float) else f"{v!s:>13}")
    return " ".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of each route (0: the whole route)")
    ap.add_argument("--seeds", default="1,2,3,4,5", help="warehouse seeds")
    ap.add_argument("--office-seed", type=int, default=1, help="seed of the office crowd case (-1: skip)")
    ap.add_argument("--office-duration", type=float, default=0.0,
                    help="seconds of the office route (0: the whole route, which the crowd walks)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    ap.add_argument("--json", default=None, help="write the rows and medians here")
    args = ap.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        ap.error(f"unknown variant(s) {', '.join(bad)}; choose from {', '.join(VARIANTS)}")
    print(" ".join(f"{c:>13s}" for c in COLS))
    rows = []
    for seed in [int(s) for s in args.seeds.split(",") if s]:
        rows += run_case(f"warehouse{seed}", "warehouse", seed, args.duration, variants)
    if args.office_seed >= 0:
        rows += run_case("office-crowd", "office", args.office_seed, args.office_duration, variants)
    summary = {}
    print("\nmedians over the warehouse seeds:")
    for v in variants:
        wr = [r for r in rows if r["variant"] == v and r["case"].startswith("warehouse")]
        if not wr:
            continue
        med = {c: median([r[c] for r in wr]) for c in COLS[4:]}
        summary[v] = med
        print(f"  {v:8s} labels before P {med['p_before']:.3f} R {med['r_before']:.3f} -> after P "
              f"{med['p_after']:.3f} R {med['r_after']:.3f}; ghosts {med['ghosts_before']:.0f} -> labels "
              f"{med['ghosts_labels']:.0f} -> {med['ghosts_after']:.0f} (ratio {med['ghosts_after'] / max(med['ghosts_before'], 1):.2f}, oracle "
              f"{med['ghosts_oracle']:.0f}); mover ghosts {med['movers_before']:.0f} -> {med['movers_after']:.0f} "
              f"(ratio {med['movers_after'] / max(med['movers_before'], 1):.2f}, oracle {med['movers_oracle']:.0f}); "
              f"missed walls {med['missed_before']:.0f} -> labels {med['missed_labels']:.0f} -> "
              f"{med['missed_after']:.0f} (oracle "
              f"{med['missed_oracle']:.0f}); "
              f"ATE {med['ate']:.3f} m (odometry {med['ate_odom']:.3f} m)")
    for r in rows:
        if r["case"] == "office-crowd":
            print(f"  office crowd, {r['variant']}: ATE {r['ate']:.3f} m, odometry {r['ate_odom']:.3f} m")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "rows": rows, "medians": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
