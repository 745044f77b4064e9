"""Which beam spacing do the 180/360-beam Freiburg scans have: 180°/(n−1) (as the bags store) or
180°/n (1° / 0.5° from −90°)? Evidence from scan matching on the raw bags against the relations.

A spacing off by a factor (1+ε) maps every bearing β to β(1+ε) around the first beam, so a rotation
Δθ between two scans is seen as Δθ(1+ε) *by every point*: scan matching absorbs it completely (the
residuals cannot tell the spacings apart) and reports a relative rotation scaled by (1+ε). The
relations give the reference rotations, so the slope of matched yaw against relation yaw, over pairs
that turn by 20° or more, measures ε: 1.0000 for the right spacing, ±0.56 % (180 beams) or ±0.28 %
(360 beams) off for the wrong one.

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


def study(folder: Path, limit: int, rng):
    from rsm_graph import match_scans, read_scans
    from rsm_graph.io.relations import read_relations
    from rsm_graph.metrics import nearest_index
    from rsm_graph.se2 import between, from_pose2, wrap_angle

    name = folder.name
    bag = folder / f"{name}.orig.bag"
    rel = read_relations(folder / f"{name}.relations")
    stored = list(read_scans(bag))
    n = stored[0].n_beams
    alt = list(read_scans(bag, beam_spacing_deg=180.0 / n))
    stamps = np.array([s.stamp for s in stored])
    i1, i2 = nearest_index(stamps, rel.t1, 1e-3), nearest_index(stamps, rel.t2, 1e-3)
    turn = np.nonzero((i1 >= 0) & (i2 >= 0) & (np.abs(rel.rel[:, 2]) > math.radians(20)))[0]
    rng.shuffle(turn)
    turn = turn[:limit]
    est = {"stored": [], "alt": []}
    for k in turn:
        a, b = stored[i1[k]], stored[i2[k]]
        guess = between(laser_pose(a), laser_pose(b))
        for key, scans in (("stored", stored), ("alt", alt)):
            m = match_scans(scans[i2[k]].points(), scans[i1[k]].points(), initial_guess=guess)
            est[key].append(from_pose2(m.pose)[2])
    ref = rel.rel[turn, 2]
    s_est, a_est = np.array(est["stored"]), np.array(est["alt"])
    # the same pairs for both: drop pairs where either match failed (> 3° from the relation)
    ok = (np.abs(wrap_angle(s_est - ref)) < math.radians(3)) & (np.abs(wrap_angle(a_est - ref)) < math.radians(3))
    print(f"{name}: {n} beams; stored spacing {math.degrees(stored[0].angles[1] - stored[0].angles[0]):.5f}°, "
          f"alternative {180.0 / n:.5f}° (expected slope if the other is right: "
          f"{(180.0 / (n - 1)) / (180.0 / n):.4f} / {(180.0 / n) / (180.0 / (n - 1)):.4f})")
    print(f"  {ok.sum()} of {len(turn)} relations turning > 20° matched within 3° under both spacings")
    for key, e in (("stored", s_est[ok]), ("alternative", a_est[ok])):
        r = ref[ok]
        slope = float(np.sum(e * r) / np.sum(r * r))
        resid = np.degrees(np.abs(wrap_angle(e - r)))
        # bootstrap the slope over pairs for an uncertainty
        boots = []
        for _ in range(400):
            j = rng.integers(0, len(r), len(r))
            boots.append(np.sum(e[j] * r[j]) / np.sum(r[j] * r[j]))
        lo, hi = np.percentile(boots, [2.5, 97.5])
        print(f"  {key:11s} slope matched/relation yaw {slope:.4f} (95% CI {lo:.4f}–{hi:.4f}); "
              f"median |yaw error| {median(list(resid)):.3f}°")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="at most 40 relations per log instead of 300")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    data = shared_data()
    for name in ("aces", "fr079"):
        study(data / "radish" / name, 40 if args.quick else 300, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
