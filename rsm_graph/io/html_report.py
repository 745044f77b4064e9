"""report.html: one self-contained page to look at a run (no network: the map is an inline PNG data URI,
the drawing is inline SVG built by inline JavaScript from an inline JSON document).

It shows the map with the trajectory and the keyframes' 95 % position ellipses; every loop-closure
verification (kept, removed by the consistency passes, rejected with its reason; hovering shows inlier
ratio, χ² and reason); the torn intervals and degenerate stretches; and a timeline of each keyframe's
match inlier ratio and condition number, linked to the map (hovering or clicking a point highlights the
keyframe on the map). The page's script is io/report_template.html; this module assembles its data.
"""
from __future__ import annotations

import base64
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from ..atomic import write_text

TEMPLATE = Path(__file__).with_name("report_template.html")
#: at most this many trajectory points are drawn (the page stays small for long logs)
MAX_TRAJECTORY_POINTS = 4000


def _num(x, digits: int = 4):
    """A finite float rounded, else None (JSON has no NaN)."""
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


def map_image(grid, max_px: int = 1600) -> dict | None:
    """{"png": data URI, "extent": [x0, x1, y0, y1]} of the occupancy grid (grey unknown, white free,
    black occupied), reduced to at most ``max_px`` pixels a side."""
    if grid is None:
        return None
    from matplotlib.image import imsave

    from .plot import display_codes

    code, extent = display_codes(grid, max_px)
    shade = (np.array([0.0, 1.0, 0.8])[code] * 255).astype(np.uint8)
    buf = io.BytesIO()
    imsave(buf, shade[::-1], cmap="gray", vmin=0, vmax=255, format="png")  # row 0 of the image is the top
    return {"png": "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii"),
            "extent": [float(v) for v in extent]}


def report_data(result, grid=None) -> dict:
    """The page's JSON document for a RunResult (and its occupancy grid, if built)."""
    rep = result.report
    kf = np.asarray(result.keyframe_poses, dtype=float)
    step = max(1, int(math.ceil(len(result.poses) / MAX_TRAJECTORY_POINTS)))
    traj = np.asarray(result.poses, dtype=float)[::step, :2]
    cov = result.keyframe_covariances
    matches = [("first", float("nan"), float("nan"))] + list(result.keyframe_matches)
    keyframes = []
    for k, (p, t) in enumerate(zip(kf, result.keyframe_stamps)):
        action, ratio, cond = matches[k] if k < len(matches) else ("", float("nan"), float("nan"))
        entry = {"k": k, "t": _num(t, 6), "x": _num(p[0]), "y": _num(p[1]), "action": action,
                 "inlier_ratio": _num(ratio), "log10_cond": _num(math.log10(cond)) if cond > 0 else None}
        if cov is not None:
            entry["cov_xy"] = [_num(cov[k, 0, 0], 9), _num(cov[k, 0, 1], 9), _num(cov[k, 1, 1], 9)]
        keyframes.append(entry)
    kept = set(result.loop_closures)
    residual = {tuple(r.keyframes): r.chi2 for r in rep.quality.loop_residuals} if rep.quality else {}
    loops = []
    for a in rep.loop_closures.attempts:
        j, i = a.keyframes
        if a.code != "accepted":
            status = "rejected"
        else:
            status = "kept" if (j, i) in kept else "removed"
        loops.append({"old": j, "new": i, "status": status, "reason": a.code, "inlier_ratio": a.inlier_ratio,
                      "gate_chi2": a.chi2, "residual_chi2": residual.get((j, i)) if status == "kept" else None})
    q = rep.quality
    return {
        "title": Path(rep.log or "run").name, "scans": rep.scans, "keyframes": keyframes,
        "trajectory": [[_num(x), _num(y)] for x, y in traj], "map": map_image(grid), "loops": loops,
        "torn": [{"from": t.keyframes[0], "to": t.keyframes[1], "stamp": t.stamp, "translation_m": t.translation_m,
                  "rotation_deg": t.rotation_deg} for t in rep.torn_intervals],
        "degenerate": [] if q is None else [{"from": s.keyframes[0], "to": s.keyframes[1], "stamps": list(s.stamps)}
                                            for s in q.degenerate_stretches],
        "gate": {"loop_chi2": _gate(result.config), "residual_chi2_95": None if q is None else q.gate_chi2},
        "summary": _summary(rep),
    }


def _gate(config) -> float:
    from ..backend.loop_closure import gate_threshold

    return round(gate_threshold(config.loop_closure), 3)


def _summary(rep) -> list[str]:
    lc, q = rep.loop_closures, rep.quality
    lines = [f"{rep.scans} scans, {rep.keyframes} keyframes, {rep.duration_s:.0f} s of log",
             f"loop closures: tried {lc.tried}, accepted {lc.accepted}, kept {lc.kept}, rejected "
             + (", ".join(f"{k} {v}" for k, v in lc.rejected.items()) or "none")]
    if q is not None:
        ls_, ms = q.loop_summary, q.match_summary
        lines.append(f"residual χ² over the 95 % gate ({q.gate_chi2:.2f}), standardised by the residual covariance: "
                     f"kept loops {ls_.standardized_over_gate} of {ls_.standardized_edges} (median "
                     f"{_fmt(ls_.standardized_median_chi2)}), scan matches {ms.standardized_over_gate} of "
                     f"{ms.standardized_edges} (median {_fmt(ms.standardized_median_chi2)}); honest: 5 %, median 2.37")
        lines.append(f"keyframe steps on odometry only: {q.odometry_only_steps} of {q.keyframe_steps} "
                     f"({100 * q.odometry_only_share:.1f} %); degenerate steps {q.degenerate_steps} in "
                     f"{len(q.degenerate_stretches)} stretch(es); torn intervals {len(rep.torn_intervals)}")
        if q.position_sigma_m:
            lines.append(f"keyframe position σ (largest axis, relative to the first keyframe): median "
                         f"{q.position_sigma_m['median']:.3f} m, max {q.position_sigma_m['max']:.3f} m")
    return lines


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def write_report_html(path: str | os.PathLike, result, grid=None) -> None:
    """Write report.html for ``result`` atomically."""
    data = json.dumps(report_data(result, grid), allow_nan=False, separators=(",", ":"))
    # inside <script>, "</" would end the element: JSON may escape the slash
    page = TEMPLATE.read_text(encoding="utf-8").replace("__REPORT_DATA__", data.replace("</", "<\\/"))
    write_text(path, page)
