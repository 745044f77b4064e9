"""Compare robust kernels on one graph: outlier-free reference, injected outliers, one solve per method.

For every method: ATE against the ground truth after SE(2) alignment (or against the outlier-free optimum
when there is no ground truth), loop-closure precision / recall (positive = accepted as an inlier, see
:data:`rsm_graph.study.solve.ACCEPTANCE_RULE`; precision = real among accepted, recall = accepted among
real), LM iterations and seconds. ``constant`` is the kernel constant in whitened units (GNC: the inlier
threshold on the squared whitened residual). Results are plain dicts so they cross process boundaries (Dask) as JSON.

With no injected outliers (a graph whose wrong loop closures are already in it, such as real place
recognition) there is no outlier-free reference and no labels: the report then leaves out the ratio to
the outlier-free ATE and precision / recall, and lists instead, per method, which loop closures it
accepted (edge indices in file order), so methods can be compared edge by edge. The report always says
on how many vertices the ATE is scored (a GPS ground truth may cover only some of them).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from ..metrics import ate
from . import outliers as outl
from .ground_truth import common
from ..backend import noise
from .solve import ACCEPTANCE_RULE, CHI2_3DOF_99, Method, parse_method, solve

DEFAULT_METHODS = ("none", "huber", "cauchy", "tukey", "geman_mcclure", "welsch", "dcs", "gnc-tls", "gnc-gm",
                   "screened", "verified")


@dataclass(frozen=True)
class MethodResult:
    kernel: str
    constant: float | None      # kernel constant (whitened units) or GNC inlier threshold on r²
    ate_m: float
    seconds: float
    iterations: int | None
    precision: float | None
    recall: float | None
    accepted: int
    outliers_accepted: int | None
    inliers_rejected: int | None
    outliers_accepted_known: bool = True  # False: no labels (nothing injected), the two counts above are None
    accepted_edges: tuple = ()            # indices into the graph's edges of the accepted loop closures


def _ratio(a: int, b: int) -> float | None:
    return a / b if b else None


def method_constant(m: Method) -> float | None:
    if m.constant is not None:
        return m.constant
    if m.auto_threshold:
        return None  # chosen per graph (see study.verify.auto_inlier_threshold)
    if m.gnc:
        return CHI2_3DOF_99
    return noise.KERNEL_DEFAULTS["geman_mcclure" if m.screened and m.kernel == "none" else m.kernel]


def evaluate(sol, ref_truth: dict, is_outlier_lc: np.ndarray | None, label: str, constant=None) -> MethodResult:
    """Scores of one solution; ``is_outlier_lc`` None means no labels (nothing injected)."""
    est, ref = common(sol.ids, sol.poses, ref_truth)
    acc = sol.lc_accepted
    iterations = None if sol.iterations < 0 else sol.iterations
    accepted_edges = tuple(int(k) for k in sol.lc_index[acc])
    if is_outlier_lc is None:
        return MethodResult(
            kernel=label, constant=constant, ate_m=ate(est, ref).rmse, seconds=sol.seconds, iterations=iterations,
            precision=None, recall=None, accepted=int(acc.sum()), outliers_accepted=None, inliers_rejected=None,
            outliers_accepted_known=False, accepted_edges=accepted_edges)
    real = ~is_outlier_lc
    tp = int((acc & real).sum())
    return MethodResult(
        kernel=label, constant=constant, ate_m=ate(est, ref).rmse, seconds=sol.seconds, iterations=iterations,
        precision=_ratio(tp, int(acc.sum())), recall=_ratio(tp, int(real.sum())), accepted=int(acc.sum()),
        outliers_accepted=int((acc & is_outlier_lc).sum()), inliers_rejected=int((~acc & real).sum()),
        accepted_edges=accepted_edges)


def scored_vertices(ids, truth: dict) -> dict:
    """How many of the graph's vertices the ATE is scored on, and which id range the truth covers."""
    n = sum(1 for k in ids if k in truth)
    return {"vertices": n, "of": len(ids), "truth_ids": [int(min(truth)), int(max(truth))] if truth else None}


def compare(graph, methods=DEFAULT_METHODS, truth: dict | None = None, specs=(), seed: int = 0,
            on_result=None) -> dict:
    """Run every method on ``graph`` + outliers; returns the JSON-ready report."""
    methods = [m if isinstance(m, Method) else parse_method(m) for m in methods]
    if not specs:
        return compare_as_given(graph, methods, truth, on_result)
    t0 = time.perf_counter()
    free = solve(graph, parse_method("none"))
    reference = truth if truth is not None else dict(zip(free.ids, free.poses))
    corrupted = outl.inject(graph, specs, seed=seed)
    g = corrupted.graph
    lc_mask = ~g.odometry_mask()
    is_outlier_lc = corrupted.is_outlier[lc_mask]
    free_est, free_ref = common(free.ids, free.poses, reference)
    report = {
        "graph": graph.source,
        "ground_truth": "given" if truth is not None else "outlier-free optimum",
        "scored": scored_vertices(free.ids, reference),
        "poses": len(free.ids),
        "edges": len(graph.edges),
        "loop_closures": int((~graph.odometry_mask()).sum()),
        "outliers": {"specs": [dataclasses.asdict(s) for s in specs], "seed": seed,
                     "count": int(corrupted.is_outlier.sum())},
        "outlier_free": {"kernel": "none", "ate_m": ate(free_est, free_ref).rmse, "seconds": free.seconds,
                         "iterations": free.iterations},
        "acceptance_rule": ACCEPTANCE_RULE,
        "kernels": [],
    }
    return _run_methods(report, g, methods, reference, is_outlier_lc, on_result, t0)


def compare_as_given(graph, methods, truth: dict | None, on_result=None) -> dict:
    """Every method on the graph exactly as given (its own loop closures, right and wrong, unlabelled).

    Scored against ``truth`` on the vertices it covers; without one, against the L2 optimum of the graph
    as given (which is no outlier-free reference when the graph has wrong loop closures: say so).
    """
    from .init import spanning_tree_poses

    t0 = time.perf_counter()
    ids, p0 = spanning_tree_poses(graph)
    if truth is None:
        l2 = solve(graph, parse_method("none"))
        reference, what = dict(zip(l2.ids, l2.poses)), "L2 optimum of the graph as given"
    else:
        reference, what = truth, "given"
    est, ref = common(ids, p0, reference)
    report = {
        "graph": graph.source,
        "ground_truth": what,
        "scored": scored_vertices(ids, reference),
        "poses": len(ids),
        "edges": len(graph.edges),
        "loop_closures": int((~graph.odometry_mask()).sum()),
        "outliers": {"specs": [], "seed": None, "count": 0,
                     "note": "none injected: the graph's loop closures are unlabelled, so precision, recall "
                             "and the outlier-free ratio are undefined"},
        "odometry_only": {"ate_m": ate(est, ref).rmse},
        "acceptance_rule": ACCEPTANCE_RULE,
        "kernels": [],
    }
    return _run_methods(report, graph, methods, reference, None, on_result, t0)


def _run_methods(report: dict, graph, methods, reference, is_outlier_lc, on_result, t0: float) -> dict:
    """Solve ``graph`` with every method, score each against ``reference`` into ``report["kernels"]``
    (``on_result`` sees each row as it comes); the seconds include building the GTSAM graph and the
    initial estimate."""
    for m in methods:
        sol = solve(graph, m)
        res = dataclasses.asdict(evaluate(sol, reference, is_outlier_lc, m.label, method_constant(m)))
        report["kernels"].append(res)
        if on_result:
            on_result(res)
    report["seconds_total"] = time.perf_counter() - t0
    return report


def _fmt(v, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def _scored_line(report: dict) -> str:
    sc = report.get("scored")
    if not sc:
        return ""
    part = "" if sc["vertices"] == sc["of"] else f" (truth ids {sc['truth_ids'][0]}–{sc['truth_ids'][1]})"
    return f"ATE scored on {sc['vertices']} of {sc['of']} vertices{part}\n"


def table_as_given(report: dict) -> str:
    head = (f"{report['graph']}: {report['poses']} poses, {report['loop_closures']} loop closures as given "
            f"(none injected: precision / recall undefined); ATE against the {report['ground_truth']}\n"
            + _scored_line(report) + f"odometry alone: ATE {report['odometry_only']['ate_m']:.4f} m\n")
    rows = [f"{'method':<18} {'const':>6} {'ATE m':>10} {'seconds':>9} {'iters':>6} {'accepted':>8}"]
    for r in report["kernels"]:
        rows.append(f"{r['kernel']:<18} {_fmt(r['constant'], '.4g'):>6} {r['ate_m']:>10.4f} {r['seconds']:>9.3f} "
                    f"{_fmt(r['iterations'], 'd'):>6} {r['accepted']:>8d}")
    return head + "\n".join(rows)


def table(report: dict) -> str:
    if "outlier_free" not in report:
        return table_as_given(report)
    free = report["outlier_free"]
    head = (f"{report['graph']}: {report['poses']} poses, {report['loop_closures']} loop closures, "
            f"+{report['outliers']['count']} outliers (seed {report['outliers']['seed']}); "
            f"ATE against the {report['ground_truth']}\n" + _scored_line(report)
            + f"outlier-free L2: ATE {free['ate_m']:.4f} m in {free['seconds']:.3f} s\n")
    rows = [f"{'kernel':<18} {'const':>6} {'ATE m':>10} {'× free':>8} {'seconds':>9} {'iters':>6} {'precision':>9} "
            f"{'recall':>7} {'out.acc':>7} {'in.rej':>7}"]
    for r in report["kernels"]:
        ratio = r["ate_m"] / free["ate_m"] if free["ate_m"] > 1e-9 else None
        rows.append(f"{r['kernel']:<18} {_fmt(r['constant'], '.4g'):>6} {r['ate_m']:>10.4f} {_fmt(ratio, '.3f'):>8} {r['seconds']:>9.3f} "
                    f"{_fmt(r['iterations'], 'd'):>6} {_fmt(r['precision'], '.3f'):>9} {_fmt(r['recall'], '.3f'):>7} "
                    f"{r['outliers_accepted']:>7d} {r['inliers_rejected']:>7d}")
    return head + "\n".join(rows)


def plot(report: dict, path) -> None:
    """Bar chart of ATE (log scale) and seconds per method, with the outlier-free ATE as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..atomic import atomic_write

    names = [r["kernel"] for r in report["kernels"]]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax1.bar(names, [r["ate_m"] for r in report["kernels"]], color="tab:blue")
    if "outlier_free" in report:
        ax1.axhline(report["outlier_free"]["ate_m"], color="k", ls="--", lw=1, label="outlier-free L2")
    else:
        ax1.axhline(report["odometry_only"]["ate_m"], color="k", ls=":", lw=1, label="odometry alone")
    ax1.set_yscale("log")
    ax1.set_ylabel("ATE (m)")
    ax1.legend()
    ax2.bar(names, [r["seconds"] for r in report["kernels"]], color="tab:orange")
    ax2.set_yscale("log")
    ax2.set_ylabel("seconds")
    for ax in (ax1, ax2):
        ax.tick_params(axis="x", rotation=45)
    fig.suptitle(f"{report['graph']} + {report['outliers']['count']} injected outliers")
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
