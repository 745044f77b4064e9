"""Which beam spacing do the 180/360-beam Freiburg scans have: 180°/(n−1) (as the bags store) or
180°/n (1° / 0.5° from −90°)? Evidence from direct scan matching of the benchmark's relation pairs.

For every relation (scan t1, scan t2) of a raw bag the two scans are matched (rsm_graph.match_scans,
odometry as the initial guess) once under each spacing, and the error relation⁻¹ ∘ estimate is taken,
as in the relation metric. Two readings:

* the relation metric itself over the pairs that both spacings matched (|rotation error| < 3°,
  |translation error| < 0.5 m; the same pairs for both), with the paired mean difference ± 1 s.e.;
* the slope of matched yaw against relation yaw over the pairs turning more than 20°. A spacing off by
  (1+ε) stretches every bearing around the first beam, which scan matching cannot see in its residuals
  but reports as rotations scaled by about (1+ε): slope 1 for the right spacing, ≈ 1 ± 0.0056 (180
  beams) or ± 0.0028 (360 beams) for the wrong one.

mit-csail (361 beams, exactly 0.5°) is the control: there 180°/n (0.4986°) is wrong by construction.

    .venv/bin/python benchmarks/beam_spacing.py [--quick]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median, shared_data  # noqa: E402


def laser_pose(scan):
    from rsm_graph.se2 import compose, from_pose2

    return compose(scan.odom_xyt(), from_pose2(scan.laser_offset))


def match_relations(folder: Path, limit: int, rng):
    """→ (n_beams, relation (K, 3), {spacing label: matched (K, 3)})."""
    from rsm_graph import match_scans, read_scans
    from rsm_graph.io.relations import read_relations
    from rsm_graph.metrics import nearest_index
    from rsm_graph.se2 import between, from_pose2

    name = folder.name
    bag = folder / f"{name}.orig.bag"
    rel = read_relations(folder / f"{name}.relations")
    stored = list(read_scans(bag))
    n = stored[0].n_beams
    variants = {"stored": stored, "180°/n": list(read_scans(bag, beam_spacing_deg=180.0 / n))}
    stamps = np.array([s.stamp for s in stored])
    i1, i2 = nearest_index(stamps, rel.t1, 1e-3), nearest_index(stamps, rel.t2, 1e-3)
    use = np.nonzero((i1 >= 0) & (i2 >= 0))[0]
    rng.shuffle(use)
    use = np.sort(use[:limit])
    est = {k: [] for k in variants}
    for k in use:
        guess = between(laser_pose(stored[i1[k]]), laser_pose(stored[i2[k]]))
        for key, scans in variants.items():
            m = match_scans(scans[i2[k]].points(), scans[i1[k]].points(), initial_guess=guess)
            est[key].append(from_pose2(m.pose))
    return n, stored, rel.rel[use], {k: np.array(v) for k, v in est.items()}


def report(name, n, stored, ref, est, rng):
    from rsm_graph.se2 import between, wrap_angle

    err = {k: between(ref, e) for k, e in est.items()}
    t_err = {k: np.hypot(e[:, 0], e[:, 1]) for k, e in err.items()}
    r_err = {k: np.degrees(np.abs(wrap_angle(e[:, 2]))) for k, e in err.items()}
    ok = np.logical_and.reduce([(r_err[k] < 3) & (t_err[k] < 0.5) for k in est])
    spacing = math.degrees(stored[0].angles[1] - stored[0].angles[0])
    print(f"{name}: {n} beams, stored spacing {spacing:.5f}°, alternative {180.0 / n:.5f}°; "
          f"{ok.sum()} of {len(ref)} relation pairs matched under both")
    keys = list(est)
    for k in keys:
        print(f"  {k:7s} relation metric on those pairs: translation {1000 * t_err[k][ok].mean():.2f} mm, "
              f"rotation {r_err[k][ok].mean():.4f}°")
    dt = 1000 * (t_err[keys[1]][ok] - t_err[keys[0]][ok])
    dr = r_err[keys[1]][ok] - r_err[keys[0]][ok]
    se = lambda x: float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")  # noqa: E731
    print(f"  paired {keys[1]} − {keys[0]}: translation {dt.mean():+.2f} ± {se(dt):.2f} mm, "
          f"rotation {dr.mean():+.4f} ± {se(dr):.4f}° (±1 s.e.)")
    turn = ok & (np.abs(ref[:, 2]) > math.radians(20))
    if turn.sum() < 5:
        print(f"  only {turn.sum()} matched pairs turn > 20°: no slope")
        return
    for k in keys:
        e, r = est[k][turn, 2], ref[turn, 2]
        slope = float(np.sum(e * r) / np.sum(r * r))
        boots = []
        for _ in range(400):
            j = rng.integers(0, len(r), len(r))
            boots.append(np.sum(e[j] * r[j]) / np.sum(r[j] * r[j]))
        lo, hi = np.percentile(boots, [2.5, 97.5])
        print(f"  {k:7s} slope matched/relation yaw over {turn.sum()} pairs turning > 20°: {slope:.4f} "
              f"(95% CI {lo:.4f}–{hi:.4f}); median |yaw error| {median(list(r_err[k][turn])):.3f}°")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="150 relations per log instead of all")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    data = shared_data()
    for name in ("aces", "fr079", "mit-csail"):
        n, stored, ref, est = match_relations(data / "radish" / name, 150 if args.quick else 10**9, rng)
        report(name, n, stored, ref, est, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
