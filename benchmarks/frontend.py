"""Front-end benchmark: accuracy, robustness, degeneracy, covariance consistency, real scans, speed.

    .venv/bin/python benchmarks/frontend.py            # the full run (the numbers in the closing note)
    .venv/bin/python benchmarks/frontend.py --quick    # a short smoke run
    .venv/bin/python benchmarks/frontend.py --only 2 --kernels l2 --pairs 61,91 --diagnose   # single pairs
    .venv/bin/python benchmarks/frontend.py --only 25 --set final_kernel=none   # check a constant everywhere
    .venv/bin/python benchmarks/frontend.py --only 2 --kernels cauchy+gm --before search_thinned=false \
        --json benchmarks/results/frontend.json   # the default against the old rule, same run, as JSON

Sections (the issue's "must show" list): 1 seed scene, 2 ray-cast pairs with movers and large initial
errors (per kernel and per case) and 2b a held-out set (disjoint seeds, sensor varied per pair) for the
default config and the l2 baseline, 3 corridor degeneracy, 4 NEES on static pairs, 5 real scans
(radish-corrected keyframes, consecutive and 5 apart), 6 speed against Open3D's registration_icp.
Medians everywhere; ratios against a baseline measured in the same run. A constant is kept only if
it helps section 2 without hurting 2b or 5, and 6 stays >= 1.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median, shared_data, write_json  # noqa: E402

from rsm_graph import se2  # noqa: E402
from rsm_graph.frontend.config import MatchConfig  # noqa: E402
from rsm_graph.frontend.matcher import match_scans  # noqa: E402
from rsm_graph.sim.scenes import scene_pair, seed_scene  # noqa: E402

KERNELS = ("l2", "huber", "tukey", "cauchy", "geman_mcclure", "em")
GRADUATED = "cauchy+gm"   # the default: cauchy, then a gated geman_mcclure final stage
BEFORE = "before"         # the default config with the --before overrides (an old rule restored)
_BEFORE: dict = {}


def kernel_config(name: str, **kw) -> MatchConfig:
    """One kernel alone (no final stage), so each row measures that kernel, or the graduated option."""
    if name == BEFORE:
        return MatchConfig(**_BEFORE, **kw)
    if name == GRADUATED:
        return MatchConfig(kernel="cauchy", final_kernel="geman_mcclure", **kw)
    return MatchConfig(kernel=name, final_kernel="none", **kw)


def default_label() -> str:
    """The row that is the default config (MatchConfig(), after any --set)."""
    cfg = MatchConfig()
    if cfg.final_kernel in ("none", cfg.kernel) or cfg.kernel == "em":
        return cfg.kernel
    if (cfg.kernel, cfg.final_kernel) == ("cauchy", "geman_mcclure"):
        return GRADUATED
    raise SystemExit(f"no benchmark row for the default {cfg.kernel} -> {cfg.final_kernel}")
SUCCESS_T, SUCCESS_R = 0.05, np.deg2rad(1.0)


def errors(true_pose, est) -> tuple[float, float]:
    e = se2.between(true_pose, est)
    return float(np.hypot(e[0], e[1])), float(abs(e[2]))


def timed_match(*args, **kw):
    t0 = time.perf_counter()
    r = match_scans(*args, **kw)
    return r, time.perf_counter() - t0


# --------------------------------------------------------------------------------- 1. seed scene
def seed_section():
    print("\n## 1. Seed scene (true motion 12 deg, (0.35, -0.10), noise 0.02)")
    s = seed_scene()
    print(f"{'kernel':<15}{'metric':<16}{'trans err (cm)':>15}{'rot err (deg)':>15}{'iters':>7}")
    for kernel in KERNELS + (GRADUATED,):
        for metric in ("point_to_point", "point_to_line"):
            r = match_scans(s.source, s.target, None, kernel_config(kernel, metric=metric))
            t, a = errors(s.true_pose, r.pose_vector())
            print(f"{kernel:<15}{metric:<16}{100 * t:>15.3f}{np.rad2deg(a):>15.4f}{r.iterations:>7}")
    r = match_scans(s.source, s.target)
    t, a = errors(s.true_pose, r.pose_vector())
    print(f"default config: {100 * t:.3f} cm, {np.rad2deg(a):.4f} deg (targets < 1 cm, < 0.1 deg)")


# --------------------------------------------------------------------------- 2. robustness pairs
def make_cases(n_pairs: int, seed: int = 7, scene_seed: int = 10_000, vary: bool = False, sensors=None):
    """Rooms and warehouses, movers 0-40 %, initial errors up to 30 deg / 1 m (random direction).

    ``vary`` also draws the sensor per pair (noise, beam count, field of view, max range, dropout)
    from ranges around the main set's fixed values: the held-out set, whose scene seeds
    (``scene_seed``) and case seed are disjoint from the main set's; each pair's sensor is appended to
    ``sensors`` (a list) if given."""
    rng = np.random.default_rng(seed)
    cases = []
    kinds = ("room", "warehouse")
    for i in range(n_pairs):
        kind = kinds[i % 2]
        mf = float(rng.uniform(0.0, 0.4))
        sensor = {}
        if vary:
            sensor = dict(noise=float(rng.uniform(0.003, 0.03)), beams=int(rng.choice([181, 271, 361, 541, 721])),
                          fov=float(np.deg2rad(rng.choice([180.0, 240.0, 270.0, 360.0]))),
                          max_range=float(rng.choice([8.0, 12.0, 20.0, 30.0])),
                          dropout=float(rng.uniform(0.0, 0.1)))
        pair = scene_pair(kind, scene_seed + i, mf, **sensor)
        if sensors is not None:
            sensors.append(sensor)
        level = float(rng.uniform(0.0, 1.0))
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        perturb = np.array([*(level * 1.0 * d), level * np.deg2rad(30.0) * rng.choice([-1, 1])])
        guess = se2.compose(pair.true_pose, perturb)
        cases.append((pair, guess, level))
    return cases


def reported(true_pose, r) -> bool:
    """Does a failed match say so itself? Not converged, or degenerate with the heading right (< 1 deg)
    and the position error along the weak direction (|cos| > 0.9 in x, y): what a caller can act on."""
    if not r.converged:
        return True
    e = se2.between(true_pose, r.pose_vector())
    if not r.degenerate or r.weak_direction is None or abs(e[2]) >= SUCCESS_R:
        return False
    v = np.asarray(r.weak_direction[:2], dtype=float)
    n = np.hypot(e[0], e[1]) * np.linalg.norm(v)
    return bool(n > 0 and abs(e[:2] @ v) / n > 0.9)


def _bin(x, edges):
    return int(np.searchsorted(edges, x, side="right") - 1)


def robustness_section(cases, kernels=KERNELS, title=None):
    """Success table per kernel; returns {kernel: per-pair success (bool array)}."""
    print(title or f"\n## 2. Ray-cast pairs: {len(cases)} pairs, movers 0-40 %, initial error up to 30 deg / 1 m")
    print("success = < 5 cm and < 1 deg; case bins by mover share and by initial error (share of 30 deg / 1 m);")
    print("degen = share flagged degenerate (warehouse lanes); ok|!deg = success among the pairs not flagged;")
    print("ok|flag = success, or a failure the match itself reports (not converged, or degenerate with the error")
    print("along its weak direction and the heading right): a separate column, 'all' is the figure")
    mover_edges, init_edges = [0, 0.1, 0.2, 0.3, 0.41], [0, 0.34, 0.67, 1.01]
    header = (f"{'kernel':<15}{'all':>7}" + "".join(f"{'room' if k == 0 else 'wareh.':>8}" for k in range(2))
              + "".join(f"{f'mv<{mover_edges[b + 1]:.1f}':>9}" for b in range(4))
              + "".join(f"{f'err<{init_edges[b + 1]:.2f}':>10}" for b in range(3))
              + f"{'degen':>7}{'ok|!deg':>8}{'ok|flag':>8}{'ms':>8}")
    print(header)
    results = {}
    for kernel in kernels:
        cfg = kernel_config(kernel)
        ok, kind_i, mv_b, in_b, ms, deg, told = [], [], [], [], [], [], []
        for _, pair, guess, level in cases:
            r, dt = timed_match(pair.source, pair.target, guess, cfg)
            t, a = errors(pair.true_pose, r.pose_vector())
            ok.append(t < SUCCESS_T and a < SUCCESS_R)
            kind_i.append(0 if pair.kind == "room" else 1)
            mv_b.append(_bin(pair.mover_fraction, mover_edges))
            in_b.append(_bin(level, init_edges))
            ms.append(1e3 * dt)
            deg.append(r.degenerate)
            told.append(ok[-1] or reported(pair.true_pose, r))
        ok, kind_i, mv_b, in_b, deg, told = map(np.asarray, (ok, kind_i, mv_b, in_b, deg, told))
        cells = [ok.mean()] + [ok[kind_i == k].mean() for k in range(2)]
        cells += [ok[mv_b == b].mean() if (mv_b == b).any() else np.nan for b in range(4)]
        cells += [ok[in_b == b].mean() if (in_b == b).any() else np.nan for b in range(3)]
        row = f"{kernel:<15}" + f"{100 * cells[0]:>6.1f}%" + "".join(f"{100 * c:>7.1f}%" for c in cells[1:3])
        row += "".join(f"{100 * c:>8.1f}%" for c in cells[3:7]) + "".join(f"{100 * c:>9.1f}%" for c in cells[7:])
        row += f"{100 * deg.mean():>6.1f}%{100 * ok[~deg].mean():>7.1f}%{100 * told.mean():>7.1f}%"
        print(row + f"{median(ms):>8.2f}")
        results[kernel] = ok
    rate = {k: float(v.mean()) for k, v in results.items()}
    best = max(rate, key=rate.get)
    default = default_label()
    summary = f"best: {best} ({100 * rate[best]:.1f} %, {np.count_nonzero(~results[best])} failures of {len(cases)})"
    if default in results:
        summary += (f"; default config = {default}: {100 * rate[default]:.1f} % "
                    f"({np.count_nonzero(~results[default])} failures)")
    print(summary + f"; {GRADUATED} = cauchy then, on matches with inlier ratio < final_max_inlier_ratio, a "
                    "geman_mcclure final stage kept where it fits clearly tighter (final_accept_z); other rows one "
                    "kernel alone")
    return results


def heldout_section(n: int, extra=()):
    """The same protocol on pairs the matcher's constants were never chosen on: disjoint scene and case
    seeds, and a sensor drawn per pair (noise 3-30 mm, 181-721 beams, 180-360 deg, 8-30 m, 0-10 % dropout)."""
    sensors: list = []
    cases = indexed(make_cases(n, seed=1007, scene_seed=60_000, vary=True, sensors=sensors))
    title = (f"\n## 2b. Held-out ray-cast pairs: {len(cases)} pairs, seeds disjoint from section 2, sensor varied "
             f"per pair; default config and the l2 baseline only")
    default = default_label()
    res = robustness_section(cases, tuple(dict.fromkeys(("l2", default, GRADUATED, *extra))), title)
    print(f"held-out: default ({default}) {100 * res[default].mean():.1f} %, {GRADUATED} "
          f"{100 * res[GRADUATED].mean():.1f} %, l2 {100 * res['l2'].mean():.1f} %")
    # short ranges in 20-40 m warehouses leave two parallel rack faces (or almost nothing) in view
    rng_m = np.array([sn["max_range"] for sn in sensors])
    print("default by max range: " + ", ".join(
        f"{r:g} m {100 * res[default][rng_m == r].mean():.1f} % ({np.count_nonzero(~res[default][rng_m == r])}"
        f"/{np.count_nonzero(rng_m == r)} failed)" for r in np.unique(rng_m)))
    if BEFORE in res:
        print(f"held-out before ({_BEFORE}): {100 * res[BEFORE].mean():.1f} %, after (default): "
              f"{100 * res[default].mean():.1f} %")
    by_range = {f"{r:g}": _summary(res[default][rng_m == r]) for r in np.unique(rng_m)}
    return cases, res, by_range


def _summary(ok) -> dict:
    """Success rate and failed pair indices of one row, for the JSON."""
    ok = np.asarray(ok)
    return {"success": float(ok.mean()), "pairs": int(ok.size), "failed": np.flatnonzero(~ok).tolist()}


def indexed(cases, only=None):
    """(index, pair, guess, level) rows, optionally only the listed indices (to rerun single pairs)."""
    rows = list(enumerate(cases))
    if only is not None:
        rows = [rows[i] for i in only]
    return [(i, *c) for i, c in rows]


def _objective(pose, source, target, sigma, cfg):
    """Our robust objective at ``pose`` with a common scale: sum of rho(r / sigma) over every source
    point under the final stage's kernel, residuals capped at the final gate (unmatched points count as
    at the gate)."""
    from rsm_graph.frontend import kernels
    from rsm_graph.frontend.evaluation import Evaluation

    gate = cfg.min_correspondence_distance
    ev = Evaluation(pose, source, target, gate, cfg, None, (None, 0.8))
    m = np.full(len(source), gate)
    m[ev.matched] = np.minimum(ev.m / np.sqrt(ev.d), gate)
    kernel = cfg.final_kernel if cfg.final_kernel != "none" else cfg.kernel
    kernel = "cauchy" if kernel == "em" else kernel
    return float(np.sum(kernels.rho(kernel, m / sigma, kernels.DEFAULT_K[kernel])))


def diagnose(cases, ok):
    """Dump every failed pair of the default config and say what kind of failure it is.

    "from truth" is our refinement started at the true pose. If it succeeds and scores better than our
    answer under our own objective, the optimiser missed a better basin (search / candidate selection);
    if our answer scores better, or the refinement from the truth itself drifts off, the objective
    prefers a wrong pose (model: mover bias or aliasing)."""
    from rsm_graph.frontend.correspondences import prepare_target, thin_along_scan
    from rsm_graph.frontend.matcher import refine

    cfg = MatchConfig()
    print("\nfailures of the default config (J = sum rho(r/sigma) of the final kernel, sigma = the smaller final "
          "sigma; from truth = refinement started at the truth):")
    print(f"{'pair':>5} {'kind':<10}{'mv':>5}{'N':>5}{'init cm/deg':>13}{'ours cm/deg':>13}{'eta':>6}"
          f"{'from truth':>12}{'J(truth)':>10}{'J(fr.tr.)':>10}{'J(ours)':>10}  verdict")
    for (i, pair, guess, _), good in zip(cases, ok):
        if good:
            continue
        tgt = prepare_target(pair.target, cfg)
        r = match_scans(pair.source, tgt, guess, cfg)
        rt = refine(pair.source, tgt, pair.true_pose, cfg, keep=thin_along_scan(pair.source, cfg.source_spacing))
        (it, ia), (ft, fa), (tt, ta) = (errors(pair.true_pose, p) for p in
                                        (guess, r.pose_vector(), rt.pose_vector()))
        sigma = min(r.sigma, rt.sigma)
        jt, jr, jo = (_objective(p, pair.source, tgt, sigma, cfg) for p in
                      (pair.true_pose, rt.pose_vector(), r.pose_vector()))
        if not np.isfinite([jt, jr, jo]).all():
            verdict = "no usable overlap (too few matched points even at the truth)"
        elif tt < SUCCESS_T and ta < SUCCESS_R:
            verdict = ("optimiser: the truth's basin scores better, not found" if jr < jo else
                       "model: our wrong pose scores better than the truth's basin (aliasing / movers)")
        else:
            verdict = "model: the objective's minimum near the truth is itself off (mover bias / degenerate)"
        print(f"{i:>5} {pair.kind:<10}{pair.mover_fraction:>5.2f}{len(pair.source):>5}"
              f"{100 * it:>7.0f}/{np.rad2deg(ia):<5.1f}{100 * ft:>7.1f}/{np.rad2deg(fa):<5.2f}"
              f"{r.inlier_ratio:>6.2f}{100 * tt:>6.1f}/{np.rad2deg(ta):<5.2f}"
              f"{jt:>10.1f}{jr:>10.1f}{jo:>10.1f}  {verdict}; true {np.round(pair.true_pose, 3)}")


# ------------------------------------------------------------------------------- 3. degeneracy
def degeneracy_section(n: int):
    print(f"\n## 3. Degeneracy: {n} corridors and {n} rooms (static, guess within 5 cm / 1 deg)")
    rng = np.random.default_rng(3)
    flagged, along, room_flag = [], [], []
    for i in range(n):
        c = scene_pair("corridor", 20_000 + i, 0.0)
        guess = se2.compose(c.true_pose, [*rng.normal(0, 0.03, 2), rng.normal(0, 0.01)])
        r = match_scans(c.source, c.target, guess)
        flagged.append(r.degenerate)
        if r.weak_direction is not None:
            v = r.weak_direction
            along.append(abs(v[:2] @ c.axis) / max(np.linalg.norm(v), 1e-12) > 0.9)
        else:
            along.append(False)
        room = scene_pair("room", 21_000 + i, 0.0)
        guess = se2.compose(room.true_pose, [*rng.normal(0, 0.03, 2), rng.normal(0, 0.01)])
        room_flag.append(match_scans(room.source, room.target, guess).degenerate)
    print(f"corridors flagged degenerate: {100 * np.mean(flagged):.1f} % (target >= 95 %), weak direction "
          f"along the corridor (|cos| > 0.9): {100 * np.mean(along):.1f} %")
    print(f"rooms flagged degenerate: {100 * np.mean(room_flag):.1f} % (target < 5 %)")


# ------------------------------------------------------------------------------------- 4. NEES
def nees_section(n: int):
    print(f"\n## 4. Covariance consistency: NEES on {n} static pairs (rooms + warehouses), ideal mean 3")
    rng = np.random.default_rng(4)
    raw, cal = [], []
    cfg_raw = MatchConfig(covariance="raw")
    for i in range(n):
        pair = scene_pair(("room", "warehouse")[i % 2], 30_000 + i, 0.0)
        guess = se2.compose(pair.true_pose, [*rng.normal(0, 0.05, 2), rng.normal(0, 0.02)])
        for cfg, out in ((cfg_raw, raw), (MatchConfig(), cal)):
            r = match_scans(pair.source, pair.target, guess, cfg)
            if not r.converged:
                continue
            # est = true ∘ Exp(e): the error lives in the right tangent space, like the covariance
            e = se2.log(se2.between(pair.true_pose, r.pose_vector()))
            out.append(float(e @ np.linalg.solve(r.covariance, e)))
    print(f"raw sigma^2 (J^T W J)^-1: median NEES {median(raw):.2f}, mean {np.mean(raw):.2f}")
    print(f"calibrated (M-estimator block sandwich): median NEES {median(cal):.2f}, mean {np.mean(cal):.2f} "
          f"(target median in [1, 9]); over-confidence of raw = {np.mean(raw) / 3:.1f}x in variance")
    return raw, cal


# --------------------------------------------------------------------------------- 5. real scans
def read_keyframes(log: Path, n: int):
    """The first ``n`` scans of a corrected log: points and the corrected laser pose of each."""
    from rsm_graph.io.scans import read_scans

    out = []
    for sc in read_scans(log, check_stamps=False):  # keyframe logs repeat stamps; only poses matter here
        if sc.odom is None:
            continue
        # FLASER laser pose = corrected pose
        out.append((sc.points(), se2.compose(se2.from_pose2(sc.odom), se2.from_pose2(sc.laser_offset))))
        if len(out) >= n:
            break
    return out


def _real_pairs(frames, gap: int, cfg: MatchConfig, chain: list):
    """Match every (i, i + gap) pair; gap 1 extends ``chain`` (our own odometry) as it goes."""
    te, re_, ms, eta = [], [], [], []
    for i in range(len(frames) - gap):
        (tgt, pa), (src, pb) = frames[i], frames[i + gap]
        if gap == 1:
            guess = se2.between(chain[-2], chain[-1]) if len(chain) > 1 else np.zeros(3)
        else:
            guess = se2.between(chain[i], chain[i + gap])
        if len(src) < 10 or len(tgt) < 10:
            if gap == 1:
                chain.append(se2.compose(chain[-1], guess))
            continue
        r, dt = timed_match(src, tgt, guess, cfg)
        if gap == 1:
            chain.append(se2.compose(chain[-1], r.pose_vector()))
        t, a = errors(se2.between(pa, pb), r.pose_vector())
        te.append(t)
        re_.append(a)
        ms.append(1e3 * dt)
        eta.append(r.inlier_ratio)
    return te, re_, ms, eta


def _real_logs(quick: bool):
    logs = sorted((shared_data() / "radish-corrected").glob("*.log.gz"))
    n = 40 if quick else 150
    return [(log.name.replace("-corrected.log.gz", ""), read_keyframes(log, n)) for log in
            logs[: 4 if quick else len(logs)]], n


def real_section(quick: bool, kernels=()):
    logs, n = _real_logs(quick)
    print(f"\n## 5. Real scans: radish-corrected keyframes (first {n} scans per log) against the corrected poses")
    print("gap 1: guess = our previous gap-1 estimate (constant velocity; identity at the start);")
    print("gap 5: guess = our own chained gap-1 matches. The reference poses are never used as guesses.")
    print(f"{'log':<20}{'gap':>4}{'pairs':>6}{'med trans (cm)':>15}{'med rot (deg)':>14}"
          f"{'<5cm&1deg':>10}{'med eta':>8}{'ms':>7}")
    summary = {1: ([], []), 5: ([], [])}
    for name, frames in logs:
        chain = [np.zeros(3)]
        for gap in (1, 5):
            te, re_, ms, eta = _real_pairs(frames, gap, MatchConfig(), chain)
            summary[gap][0].extend(te)
            summary[gap][1].extend(re_)
            ok = np.mean([(t < 0.05 and a < np.deg2rad(1)) for t, a in zip(te, re_)]) if te else float("nan")
            print(f"{name:<20}{gap:>4}{len(te):>6}{100 * median(te):>15.2f}{np.rad2deg(median(re_)):>14.3f}"
                  f"{100 * ok:>9.1f}%{median(eta):>8.2f}{median(ms):>7.2f}")
    for gap, (te, re_) in summary.items():
        print(f"all logs, gap {gap}: median {100 * median(te):.2f} cm, {np.rad2deg(median(re_)):.3f} deg "
              f"over {len(te)} pairs")
    if kernels:
        print("\nper kernel, all logs (same protocol; mean of the per-log medians weighs every log alike):")
        print(f"{'kernel':<15}{'gap':>4}{'med trans (cm)':>15}{'med rot (deg)':>14}{'mean of log medians (cm)':>26}"
              f"{'<5cm&1deg':>10}")
        for kernel in kernels:
            for gap in (1, 5):
                te_all, re_all, per_log = [], [], []
                for _, frames in logs:
                    chain = [np.zeros(3)]
                    if gap == 5:
                        _real_pairs(frames, 1, kernel_config(kernel), chain)
                    te, re_, _, _ = _real_pairs(frames, gap, kernel_config(kernel), chain)
                    te_all += te
                    re_all += re_
                    per_log.append(median(te))
                ok = np.mean([(t < 0.05 and a < np.deg2rad(1)) for t, a in zip(te_all, re_all)])
                print(f"{kernel:<15}{gap:>4}{100 * median(te_all):>15.2f}{np.rad2deg(median(re_all)):>14.3f}"
                      f"{100 * np.mean(per_log):>26.2f}{100 * ok:>9.1f}%")


# ------------------------------------------------------------------------------------ 6. speed
def speed_section(cases):
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "all"
    print(f"\n## 6. Speed on {len(cases)} pairs with a good guess (<= 10 cm / 2 deg): ours vs Open3D "
          f"(process on {cores} core(s))")
    try:
        import open3d as o3d
    except ImportError as exc:   # not installed, or its system libraries (libusb-1.0) are missing
        print(f"open3d unavailable ({exc}; .venv/bin/pip install open3d, apt-get install libusb-1.0-0): skipped")
        return
    reg = o3d.pipelines.registration
    rng = np.random.default_rng(6)
    # wall-clock and process CPU time: the machine may be shared, and CPU time (all threads of the
    # process, so Open3D's OpenMP workers count too) is what load does not inflate
    ours, o3d_ms, ours_ok, o3d_ok, ours_cpu, o3d_cpu = [], [], [], [], [], []
    for pair, _, _ in cases:
        guess = se2.compose(pair.true_pose, [*rng.uniform(-0.07, 0.07, 2), rng.uniform(-0.035, 0.035)])
        t0, c0 = time.perf_counter(), time.process_time()
        r = match_scans(pair.source, pair.target, guess)
        ours.append(1e3 * (time.perf_counter() - t0))
        ours_cpu.append(1e3 * (time.process_time() - c0))
        t, a = errors(pair.true_pose, r.pose_vector())
        ours_ok.append(t < SUCCESS_T and a < SUCCESS_R)

        t0, c0 = time.perf_counter(), time.process_time()
        src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.c_[pair.source, np.zeros(len(pair.source))]))
        tg = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.c_[pair.target, np.zeros(len(pair.target))]))
        tg.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(5))
        nr = np.asarray(tg.normals)
        nr[:, 2] = 0.0   # in-plane normals for a planar scan
        norm = np.linalg.norm(nr, axis=1, keepdims=True)
        tg.normals = o3d.utility.Vector3dVector(np.where(norm > 1e-9, nr / np.maximum(norm, 1e-9), [1, 0, 0]))
        init = np.eye(4)
        init[:2, :2] = se2.rot(guess[2])
        init[:2, 3] = guess[:2]
        est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=0.1))
        res = reg.registration_icp(src, tg, 0.5, init, est, reg.ICPConvergenceCriteria(max_iteration=30))
        o3d_ms.append(1e3 * (time.perf_counter() - t0))
        o3d_cpu.append(1e3 * (time.process_time() - c0))
        T = np.asarray(res.transformation)
        t, a = errors(pair.true_pose, [T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])
        o3d_ok.append(t < SUCCESS_T and a < SUCCESS_R)
    print(f"ours (target prepared per call): median {median(ours):.2f} ms wall, {median(ours_cpu):.2f} ms CPU, "
          f"success {100 * np.mean(ours_ok):.1f} %")
    print(f"Open3D registration_icp (p2plane + Tukey, normals per call): median {median(o3d_ms):.2f} ms wall, "
          f"{median(o3d_cpu):.2f} ms CPU, success {100 * np.mean(o3d_ok):.1f} %")
    print(f"ratio Open3D / ours: {median(o3d_ms) / median(ours):.2f}x wall, {median(o3d_cpu) / median(ours_cpu):.2f}x "
          f"CPU (>= 1 means ours is not slower)")


def _parse_items(items) -> dict:
    """KEY=VALUE strings (YAML values) as a dict."""
    import yaml

    over = {}
    for item in items:
        key, _, value = item.partition("=")
        over[key] = yaml.safe_load(value)
    return over


def _override_defaults(items):
    """Rebind this module's MatchConfig and match_scans so every section uses the overridden defaults."""
    from rsm_graph.config import from_dict, to_dict

    base_cls, base_match = MatchConfig, match_scans
    over = _parse_items(items)
    default = from_dict(base_cls, {**to_dict(base_cls()), **over}, where="--set")
    print(f"defaults overridden: {over}")

    def config(**kw):
        return from_dict(base_cls, {**to_dict(default), **kw}, where="--set") if kw else default

    def match(source, target, initial_guess=None, config_=None, *args, **kw):
        return base_match(source, target, initial_guess, config_ or default, *args, **kw)

    globals().update(MatchConfig=config, match_scans=match)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a short run (fewer pairs, fewer logs)")
    ap.add_argument("--only", default="123456", help="sections to run, e.g. 25")
    ap.add_argument("--real-kernels", action="store_true",
                    help="section 5 also compares every kernel on the real logs (about 6x longer)")
    ap.add_argument("--pairs", type=lambda t: [int(x) for x in t.split(",")],
                    help="section 2: run only these pair indices of the 510, e.g. 61,91")
    ap.add_argument("--kernels", help="section 2: comma-separated kernels (default: all; --quick: three); "
                                      f"the default config and {GRADUATED} always run")
    ap.add_argument("--diagnose", action="store_true",
                    help="section 2: dump every failure of the default config (truth vs answer under our objective)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a MatchConfig default in every section (YAML value), e.g. final_kernel=none: "
                         "how a constant is checked on the held-out set and the real pairs, not only on section 2")
    ap.add_argument("--before", action="append", default=[], metavar="KEY=VALUE",
                    help="sections 2 and 2b: add a row 'before', the default config with these overrides (an old "
                         "rule restored), measured in the same run")
    ap.add_argument("--json", metavar="PATH", help="sections 2 and 2b: write every row's success and failures")
    ap.add_argument("--all-cores", action="store_true",
                    help="section 6: let Open3D use every core (default: the process is pinned to one core, the "
                         "same resources as our single-threaded matcher; Open3D ignores OMP_NUM_THREADS)")
    ns = ap.parse_args(argv)
    if ns.set:
        _override_defaults(ns.set)
    _BEFORE.update(_parse_items(ns.before))
    extra = (BEFORE,) if ns.before else ()
    out: dict = {}
    n_pairs = 60 if ns.quick else 510
    cases = make_cases(n_pairs) if set(ns.only) & {"2", "6"} else []
    if "1" in ns.only:
        seed_section()
    if "2" in ns.only:
        kernels = (tuple(ns.kernels.split(",")) if ns.kernels else
                   ("huber", "tukey", "em") if ns.quick else KERNELS)
        for must in (default_label(), GRADUATED, *extra):
            if must not in kernels:
                kernels += (must,)
        rows = indexed(cases, ns.pairs)
        res = robustness_section(rows, kernels)
        out["main"] = {k: _summary(v) for k, v in res.items()}
        if ns.diagnose:
            diagnose(rows, res[default_label()])
        if ns.pairs is None:
            held, hres, by_range = heldout_section(60 if ns.quick else 400, extra)
            out["heldout"] = {k: _summary(v) for k, v in hres.items()}
            out["heldout_default_by_max_range"] = by_range
            if ns.diagnose:
                diagnose(held, hres[default_label()])
    if "3" in ns.only:
        degeneracy_section(20 if ns.quick else 100)
    if "4" in ns.only:
        nees_section(30 if ns.quick else 200)
    if "5" in ns.only:
        real_section(ns.quick, KERNELS + (GRADUATED,) if ns.real_kernels else (GRADUATED,))
    if "6" in ns.only:
        if not ns.all_cores and hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        speed_section(cases[: 40 if ns.quick else 200])
    if ns.json and out:
        write_json(ns.json, "frontend", {"default": default_label(), "set": ns.set, "before": _BEFORE, **out})
    return 0


if __name__ == "__main__":
    sys.exit(main())
