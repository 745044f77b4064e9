"""How honest the keyframe covariances are: NEES of the keyframe poses against the simulator's ground truth.

For the demo log (warehouse, seed 1) and simulated warehouse logs of other seeds: run the default pipeline,
take its keyframe poses and their marginal covariances (body tangent frame, :mod:`rsm_graph.backend.marginals`)
and the true laser poses at the keyframe stamps, put the truth in the run's gauge (the first keyframe
coincides: the covariances are relative to it), and compute NEES = eᵀ Σ⁻¹ e, e = Log(T̂⁻¹ ∘ T). Honest
covariances give χ²(3) values: median 2.37, mean 3. The bar is a median within [0.5, 2] × 3.

Printed with a baseline measured in the same run: the covariances GTSAM reports when the graph is linearised
with the run's robust kernel (its weights at the optimum scale every edge), and the NEES of position (2 dof)
and heading (1 dof) alone, which say which part is off. A third row, the "local-map model", is the
marginal of a graph in which each match and loop constrains the local maps it was matched between
(:func:`local_map_covariances`), and per edge kind the NEES of the edges themselves against the truth
(:func:`edge_consistency`) says which edges are over- or under-confident. A keyframe's error relative to
the first is mostly one realisation of the run's drift, shared by its neighbours, so each run's median is
nearly a single draw; the NEES of relative poses over a few spans of keyframes under the joint covariance
(:func:`relative_nees`, many nearly independent samples) shows the covariances' scale at each range.

    .venv/bin/python benchmarks/uncertainty.py                     # demo + seeds 2, 3 (the whole route)
    .venv/bin/python benchmarks/uncertainty.py --seeds 2 --duration 60
    .venv/bin/python benchmarks/uncertainty.py --json benchmarks/results/uncertainty.json
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import REPO, median, write_json  # noqa: E402

sys.path.insert(0, str(REPO))

BAR = (1.5, 6.0)  # [0.5, 2] x 3 dof
SPANS = (1, 10, 50)  # keyframe spans of the relative-pose NEES (about 0.3 m, 3 m, 15 m of travel)


def nees_parts(est, truth, cov) -> dict:
    """NEES of the whole pose (3 dof), the position (2 dof) and the heading (1 dof), per keyframe."""
    from rsm_graph import se2
    from rsm_graph.backend.marginals import nees

    err = se2.log(se2.between(est, truth))
    pos = np.einsum("ni,ni->n", err[:, :2], np.linalg.solve(cov[:, :2, :2], err[:, :2, None])[..., 0])
    return {"pose": nees(est, truth, cov), "position": pos, "heading": err[:, 2] ** 2 / cov[:, 2, 2]}


def _map_keys(edge, submap: int, loop_submap: int):
    """(keyframes of the target local map, of the source local map) an edge was matched between; the
    two end keyframes alone for odometry."""
    i, j = edge.i, edge.j
    if edge.kind == "match":
        return range(max(0, j - submap), j), [j]
    if edge.kind == "loop":
        return range(max(0, i - loop_submap), min(j, i + loop_submap + 1)), range(max(0, j - submap + 1), j + 1)
    return [i], [j]


def local_map_covariances(graph, est, submap: int, loop_submap: int) -> np.ndarray:
    """(N, 3, 3) body-frame marginals of a comparison model in which every match and loop measures its
    source local map against its target local map: linearised, the edge's error depends on the mean
    perturbation of each map's keyframes (moved into the end keyframe's frame), not on its two end
    keyframes alone. Dense, gauge: the first keyframe."""
    p = joint_covariance(graph, est, lambda e: _map_keys(e, submap, loop_submap))
    return np.array([p[3 * k:3 * k + 3, 3 * k:3 * k + 3] for k in range(len(est))])


def joint_covariance(graph, est, map_keys=None) -> np.ndarray:
    """(3N, 3N) joint body-frame covariance of all keyframes, the inverse of the Gaussian graph's
    information at ``est`` (dense; gauge: the first keyframe, whose rows and columns are zero).
    ``map_keys(edge)``: the (target, source) keyframes whose mean perturbation the edge's error depends
    on (default its two ends, the graph itself; :func:`local_map_covariances` passes local maps)."""
    from rsm_graph import se2

    n = len(est)
    h = np.zeros((3 * n, 3 * n))
    for e in graph.edges:
        tk, sk = ([e.i], [e.j]) if map_keys is None else map_keys(e)
        a = np.zeros((3, 3 * n))
        ad = se2.adjoint(se2.between(est[e.j], est[e.i]))
        for t in tk:
            a[:, 3 * t:3 * t + 3] -= ad @ se2.adjoint(se2.between(est[e.i], est[t])) / len(tk)
        for s_ in sk:
            a[:, 3 * s_:3 * s_ + 3] += se2.adjoint(se2.between(est[e.j], est[s_])) / len(sk)
        h += a.T @ e.information @ a
    p = np.zeros((3 * n, 3 * n))
    p[3:, 3:] = np.linalg.inv(h[3:, 3:])
    return p


def relative_nees(est, truth, joint, span: int) -> np.ndarray:
    """NEES of the relative poses T_k⁻¹T_{k+span} against the truth under the joint covariance.

    A keyframe's error relative to the first one is mostly the run's one realisation of drift and
    loop-closure error, shared by neighbouring keyframes, so the median over a run's keyframes is nearly a
    single draw; relative poses over a short span are many nearly independent samples and test the
    covariances' local shape and scale."""
    from rsm_graph import se2

    out = []
    for a in range(0, len(est) - span):
        b = a + span
        e = se2.log(se2.between(se2.between(est[a], est[b]), se2.between(truth[a], truth[b])))
        j = se2.adjoint(se2.between(est[b], est[a]))
        paa, pbb = joint[3 * a:3 * a + 3, 3 * a:3 * a + 3], joint[3 * b:3 * b + 3, 3 * b:3 * b + 3]
        pab = joint[3 * a:3 * a + 3, 3 * b:3 * b + 3]
        c = pbb + j @ paa @ j.T - j @ pab - pab.T @ j.T
        out.append(float(e @ np.linalg.solve(c, e)))
    return np.array(out)


def edge_consistency(graph, est, truth, submap: int, loop_submap: int) -> dict:
    """Which edges are over- or under-confident, against the truth: per kind, the median of eᵀC⁻¹e with
    e = Log(z⁻¹ ∘ T_i⁻¹T_j) (χ²(3): 2.37); for matches, the lag-1 correlation of consecutive errors.

    A keyframe is matched against the local map of the ``submap`` keyframes before it (placed at their
    estimates), not against the previous keyframe alone; a loop matches the local map of the new keyframe
    against the ``loop_submap`` keyframes either side of the old one. So each
    match's error is the new keyframe's misregistration to that map minus the previous keyframe's: about
    twice the matcher's covariance, and −0.5 correlated with the next one, errors that do not accumulate
    along the chain as independent edges would. "local map" re-measures each match and loop against the
    mean true perturbation of its maps' keyframes, which takes that part out."""
    from rsm_graph import se2

    xi = se2.log(se2.between(est, truth))
    out: dict = {}
    for e in graph.edges:
        i, j = e.i, e.j
        plain = se2.log(se2.between(e.measurement, se2.between(truth[i], truth[j])))
        tk, sk = _map_keys(e, submap, loop_submap)
        ad = se2.adjoint(se2.between(est[j], est[i]))
        local = se2.log(se2.between(e.measurement, se2.between(est[i], est[j])))
        local = local - sum(ad @ se2.adjoint(se2.between(est[i], est[t])) @ xi[t] for t in tk) / len(tk) \
            + sum(se2.adjoint(se2.between(est[j], est[s])) @ xi[s] for s in sk) / len(sk)
        out.setdefault(e.kind, []).append((plain, local, np.linalg.cholesky(e.covariance)))
    res = {}
    for kind, rows in out.items():
        w = np.array([np.linalg.solve(c, p) for p, _, c in rows])
        wl = np.array([np.linalg.solve(c, loc) for _, loc, c in rows])
        res[kind] = {"edges": len(rows), "nees_median": float(np.median(np.sum(w ** 2, axis=1))),
                     "heading_nees_median": float(np.median(w[:, 2] ** 2))}
        if kind != "odometry":
            res[kind]["local_map_nees_median"] = float(np.median(np.sum(wl ** 2, axis=1)))
        if kind == "match" and len(w) > 2:
            res[kind]["lag1_correlation"] = [float(np.corrcoef(w[:-1, a], w[1:, a])[0, 1]) for a in range(3)]
    return res


def one_case(name: str, log: Path, gt_path: Path, config) -> dict:
    from rsm_graph import se2
    from rsm_graph.backend.marginals import keyframe_covariances
    from rsm_graph.io.tum import read_tum
    from rsm_graph.pipeline import run_pipeline

    res = run_pipeline(log, config, progress=False)
    gt_stamps, gt = read_tum(gt_path)
    idx = np.searchsorted(gt_stamps, res.keyframe_stamps)
    if not np.allclose(gt_stamps[idx], res.keyframe_stamps, atol=1e-6):
        sys.exit(f"{gt_path}: ground truth is not at the keyframe stamps")
    truth = gt[idx]
    # the truth in the run's gauge: the first keyframe coincides
    aligned = se2.compose(res.keyframe_poses[0], se2.between(truth[0], truth))
    est = res.keyframe_poses
    b = config.backend
    covs = {"gaussian (written)": keyframe_covariances(res.graph, est, frame="body"),
            f"robust-linearised ({b.kernel})": keyframe_covariances(res.graph, est, frame="body", kernel=b.kernel,
                                                                   kernel_constant=b.kernel_constant),
            "local-map model": local_map_covariances(res.graph, est, config.submap.keyframes,
                                                     config.loop_closure.submap_keyframes)}
    joint = joint_covariance(res.graph, est)
    q = res.report.quality
    out = {"log": str(log), "keyframes": len(est), "loop_closures": res.report.loop_closures.kept,
           "standardized_residual_median": {"loop": q.loop_summary.standardized_median_chi2,
                                            "match": q.match_summary.standardized_median_chi2},
           "ate_keyframes_m": float(np.sqrt(np.mean(np.sum((aligned[:, :2] - est[:, :2]) ** 2, axis=1)))),
           "methods": {}, "edges": edge_consistency(res.graph, est, aligned, config.submap.keyframes,
                                             config.loop_closure.submap_keyframes)}
    for label, cov in covs.items():
        parts = nees_parts(est[1:], aligned[1:], cov[1:])
        out["methods"][label] = {
            "nees_median": float(np.median(parts["pose"])), "nees_mean": float(np.mean(parts["pose"])),
            "position_nees_median": float(np.median(parts["position"])),
            "heading_nees_median": float(np.median(parts["heading"])),
            "share_over_chi2_95": float(np.mean(parts["pose"] > 7.814727903251179)),
            "position_sigma_median_m": float(np.median(np.sqrt(np.linalg.eigvalsh(cov[1:, :2, :2])[:, -1])))}
    print(f"{name:10s} keyframes {len(est):4d}, loops {out['loop_closures']:3d}, keyframe ATE "
          f"{out['ate_keyframes_m']:.3f} m; without ground truth: standardised residual χ² median loops "
          f"{q.loop_summary.standardized_median_chi2}, matches {q.match_summary.standardized_median_chi2} (χ²(3): 2.37)")
    out["relative_nees_median"] = {str(span): float(np.median(relative_nees(est, aligned, joint, span)))
                                   for span in SPANS}
    print("  relative poses over k keyframes, NEES median under the joint covariance: "
          + ", ".join(f"k={k} {v:.2f}" for k, v in out["relative_nees_median"].items()))
    for kind, m in out["edges"].items():
        print(f"  {kind:9s} edges {m['edges']:4d}: NEES of the edge against the truth median {m['nees_median']:6.2f} "
              f"(heading {m['heading_nees_median']:.2f})"
              + (f", against its local maps {m['local_map_nees_median']:.2f}" if "local_map_nees_median" in m else "")
              + (f", lag-1 correlation x y θ {' '.join(f'{c:+.2f}' for c in m['lag1_correlation'])}"
                 if "lag1_correlation" in m else ""))
    for label, m in out["methods"].items():
        print(f"  {label:28s} NEES median {m['nees_median']:8.2f} (position {m['position_nees_median']:7.2f}, "
              f"heading {m['heading_nees_median']:7.2f}), mean {m['nees_mean']:8.2f}, >χ²95 "
              f"{100 * m['share_over_chi2_95']:5.1f} %, σ_xy median {m['position_sigma_median_m']:.3f} m")
    return out


def main(argv=None) -> int:
    from dataclasses import replace

    from rsm_graph.commands.demo import DATA
    from rsm_graph.pipeline import load_config
    from rsm_graph.sim.simulate import SimConfig, generate, write_log
    from rsm_graph.sim.world import load_world

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[2, 3], help="simulator seeds besides the demo")
    ap.add_argument("--duration", type=float, default=None, help="seconds of the simulated route (default: all)")
    ap.add_argument("--no-demo", action="store_true")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    config = load_config(REPO / "configs" / "default.yaml")
    cases = {}
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_demo:
            cases["demo"] = one_case("demo", DATA / "demo.clf.gz", DATA / "demo.gt.tum", config)
        for seed in args.seeds:
            log = generate(load_world("warehouse"), replace(SimConfig(), duration=args.duration), seed)
            paths = write_log(log, Path(tmp), f"seed{seed}")
            cases[f"seed {seed}"] = one_case(f"seed {seed}", paths["log"], paths["gt"], config)
    labels = list(next(iter(cases.values()))["methods"])
    summary = {}
    print(f"\nmedian over cases of the per-case NEES median (bar: within [{BAR[0]}, {BAR[1]}]):")
    for label in labels:
        meds = [c["methods"][label]["nees_median"] for c in cases.values()]
        inside = all(BAR[0] <= m <= BAR[1] for m in meds)
        summary[label] = {"nees_median_per_case": meds, "median": median(meds), "all_cases_within_bar": inside}
        print(f"  {label:28s} {median(meds):8.2f}  per case {', '.join(f'{m:.2f}' for m in meds)}  "
              f"{'all within the bar' if inside else 'NOT all within the bar'}")
    base, ours = labels[1], labels[0]
    print(f"  ratio robust-linearised / gaussian median NEES: {summary[base]['median'] / summary[ours]['median']:.2f}")
    if args.json:
        write_json(args.json, "uncertainty", {"bar": BAR, "cases": cases, "summary": summary,
                                              "duration": args.duration})
    return 0


if __name__ == "__main__":
    sys.exit(main())
