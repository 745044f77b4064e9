"""Compare robust kernels on one graph: outlier-free reference, injected outliers, one solve per method.

For every method: ATE against the ground truth after SE(2) alignment (or against the outlier-free optimum
when there is no ground truth), loop-closure precision / recall (positive = accepted as an inlier, see
:data:`rsm_graph.study.solve.ACCEPTANCE_RULE`; precision = real among accepted, recall = accepted among
real), LM iterations and seconds. ``constant`` is the kernel constant in whitened units (GNC: the inlier
threshold on the squared whitened residual). Results are plain dicts so they cross process boundaries (Dask) as JSON.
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
                   "screened")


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
    outliers_accepted: int
    inliers_rejected: int


def _ratio(a: int, b: int) -> float | None:
    return a / b if b else None


def method_constant(m: Method) -> float | None:
    if m.constant is not None:
        return m.constant
    if m.gnc:
        return CHI2_3DOF_99
    return noise.KERNEL_DEFAULTS["geman_mcclure" if m.screened and m.kernel == "none" else m.kernel]


def evaluate(sol, ref_truth: dict, is_outlier_lc: np.ndarray, label: str, constant=None) -> MethodResult:
    est, ref = common(sol.ids, sol.poses, ref_truth)
    acc = sol.lc_accepted
    real = ~is_outlier_lc
    tp = int((acc & real).sum())
    return MethodResult(
        kernel=label, constant=constant, ate_m=ate(est, ref).rmse, seconds=sol.seconds,
        iterations=None if sol.iterations < 0 else sol.iterations,
        precision=_ratio(tp, int(acc.sum())), recall=_ratio(tp, int(real.sum())), accepted=int(acc.sum()),
        outliers_accepted=int((acc & is_outlier_lc).sum()), inliers_rejected=int((~acc & real).sum()))


def compare(graph, methods=DEFAULT_METHODS, truth: dict | None = None, specs=(), seed: int = 0,
            on_result=None) -> dict:
    """Run every method on ``graph`` + outliers; returns the JSON-ready report."""
    methods = [m if isinstance(m, Method) else parse_method(m) for m in methods]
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
    for m in methods:
        sol = solve(g, m)  # seconds include building the GTSAM graph and the initial estimate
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


def table(report: dict) -> str:
    free = report["outlier_free"]
    head = (f"{report['graph']}: {report['poses']} poses, {report['loop_closures']} loop closures, "
            f"+{report['outliers']['count']} outliers (seed {report['outliers']['seed']}); "
            f"ATE against the {report['ground_truth']}\n"
            f"outlier-free L2: ATE {free['ate_m']:.4f} m in {free['seconds']:.3f} s\n")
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
    ax1.axhline(report["outlier_free"]["ate_m"], color="k", ls="--", lw=1, label="outlier-free L2")
    ax1.set_yscale("log")
    ax1.set_ylabel("ATE (m)")
    ax1.legend()
    ax2.bar(names, [r["seconds"] for r in report["kernels"]], color="tab:orange")
    ax2.set_yscale("log")
    ax2.set_ylabel("seconds")
    for ax in (ax1, ax2):
        ax.tick_params(axis="x", rotation=45)
    fig.suptitle(f"{report['graph']} + {report['outliers']['count']} outliers")
    fig.tight_layout()
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
