"""Rewrite the benchmark tables of README.md and docs/benchmarks.md from the benchmarks' JSON results.

Every benchmark that takes ``--json PATH`` writes its measured rows, the command line that produced them
and the commit it ran on; the committed files live in ``benchmarks/results/NAME.json``. The tables in the
documentation sit between ``<!-- bench:SECTION:start -->`` and ``<!-- bench:SECTION:end -->`` markers and
are rendered from those files only, so no figure in them is typed by hand. A section whose results file
is absent is an error (remove the section or produce the file), and so is a results file without its
section.

    .venv/bin/python benchmarks/make_docs.py            # rewrite the tables
    .venv/bin/python benchmarks/make_docs.py --check    # exit 1 if a table differs from the JSON
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
TARGETS = (REPO / "README.md", REPO / "docs" / "benchmarks.md")
MARKER = re.compile(r"<!-- bench:([a-z_]+):start -->\n(.*?)<!-- bench:\1:end -->", re.S)


class DocsError(Exception):
    """A results file or a marker the generator cannot use; the message names it."""


# ---------------------------------------------------------------------------------------------- loading

def load_results(folder: Path = RESULTS) -> dict[str, dict]:
    """{benchmark name: {"command", "commit", "results"}} for every ``*.json`` in ``folder``.

    A file written by ``common.write_json`` carries its command and commit; a bare results dict (as
    benchmarks/kernels.py writes) is taken as the results, with the command unknown."""
    out = {}
    for path in sorted(folder.glob("*.json")):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise DocsError(f"{path}: not a readable JSON file ({exc})") from None
        if isinstance(doc, dict) and "results" in doc and "benchmark" in doc:
            out[path.stem] = {"command": doc.get("command"), "commit": doc.get("commit"), "results": doc["results"]}
        else:
            out[path.stem] = {"command": None, "commit": None, "results": doc}
    return out


# ------------------------------------------------------------------------------------------- formatting

def _f(x, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _provenance(entry: dict, name: str) -> str:
    if entry["command"]:
        cmd = f"`{entry['command']}`"
    else:
        cmd = f"written by `.venv/bin/python benchmarks/{name}.py` (the file records no command line)"
    commit = f", commit `{entry['commit']}`" if entry.get("commit") else ""
    return f"Source: `benchmarks/results/{name}.json`{commit}; command: {cmd}."


def _command(entry: dict, name: str) -> str:
    """The recorded command without its ``--json PATH`` (the figures do not need the file)."""
    if not entry["command"]:
        return f"`.venv/bin/python benchmarks/{name}.py`"
    return "`" + re.sub(r" --json(?:=| )\S+", "", entry["command"]) + "`"


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


# ------------------------------------------------------------------------------------ per-benchmark tables

def demo_table(entry: dict) -> str:
    r = entry["results"]
    ablation = [k for k in ("ate_matcher_l2", "ate_backend_none", "ate_policy_off") if k in r["rows"][0]]
    header = ["seed", "scans", "ATE robust (m)", "ATE plain (m)", "plain / robust", "relations robust (mm)",
              "relations plain (mm)", "dynamic precision", "recall", "simulator (scans/s)", "pipeline wall (s)"]
    names = {"ate_matcher_l2": "ATE, matcher L2 alone (m)", "ate_backend_none": "ATE, back-end kernel none (m)",
             "ate_policy_off": "ATE, edge policy off (m)"}
    header += [names[k] for k in ablation]

    def cells(label, row):
        return [label, str(round(row["scans"])), _f(row["ate_robust"], 4), _f(row["ate_l2"], 4),
                _f(row["ratio"], 1) + "×", _f(1000 * row["rel_robust"], 1), _f(1000 * row["rel_l2"], 1),
                _f(row["precision"], 2), _f(row["recall"], 2), _f(row["sim_scans_per_s"], 0),
                _f(row["pipeline_s"], 1)] + [_f(row[k], 4) for k in ablation]

    rows = [cells(str(row["seed"]), row) for row in r["rows"]]
    rows.append([f"**{c}**" for c in cells("median", r["median"])])
    span = "the whole route" if r.get("duration_s") is None else f"the first {r['duration_s']:g} s"
    return (f"Simulated warehouse, {span}, seeds 1–{len(r['rows'])}; robust default against the plain "
            f"pipeline (L2 everywhere, no edge policy), both scored against the simulator's ground truth. "
            f"Lowest ratio plain / robust: {r['min_ratio']:.1f}×.\n\n" + _table(header, rows))


def _radish_against(row: dict, pub: dict) -> str:
    if row["variant"] == "raw odometry":
        return f"published raw odometry {pub['raw_odometry_m']} m / {pub['raw_odometry_deg']}°"
    if row["variant"].startswith("odom"):
        return f"{row['trans_mean_m'] / pub['kummerle_scan_matching_m']:.2f}× Kümmerle scan matching"
    return (f"{row['trans_mean_m'] / pub['cartographer_m']:.2f}× / {row['rot_mean_deg'] / pub['cartographer_deg']:.2f}×"
            " Cartographer")


def radish_table(entry: dict) -> str:
    r = entry["results"]
    header = ["log", "variant", "translation (m)", "rotation (°)", "loop closures", "CPU (s)", "× real time",
              "torn intervals", "against"]
    rows = []
    for row in r["rows"]:
        pub = r["published"][row["log"]]
        timed = "cpu_s" in row
        torn = "" if not timed else (f"{row['torn']} (max {row['torn_max_m']:.2f} m)" if row["torn"] else "0")
        rows.append([row["log"], row["variant"],
                     f"{row['trans_mean_m']:.4f} ± {row['trans_std_m']:.4f}",
                     f"{row['rot_mean_deg']:.3f} ± {row['rot_std_deg']:.3f}",
                     str(row["loop_closures"]) if timed else "",
                     _f(row["cpu_s"], 1) if timed else "",
                     _f(row["duration_s"] / row["cpu_s"], 0) + "×" if timed else "",
                     torn, _radish_against(row, pub)])
    pub = _table(["log", "Kümmerle et al. 2009, scan matching (m)", "Hess et al. 2016, Cartographer (m / °)"],
                 [[k, str(p["kummerle_scan_matching_m"]), f"{p['cartographer_m']} / {p['cartographer_deg']}"]
                  for k, p in r["published"].items()])
    return (_table(header, rows) + "\n\nPublished figures the last column compares with:\n\n" + pub)


def generalization_table(entry: dict) -> str:
    r = entry["results"]
    rows = []
    for row in r["rows"]:
        ratio = row["error"] / row["odom_error"] if row["odom_error"] else None
        rows.append([row["log"], "on" if row["loops"] else "off", row["metric"], _f(row["error"], 4),
                     _f(row["odom_error"], 4), _f(ratio, 2), str(row["events"]), str(row["ref_events"]),
                     str(row["unsupported_jumps"]), _f(row["cpu_s"], 0)])
    summary = []
    for loops in (True, False):
        sel = [row for row in r["rows"] if row["loops"] == loops]
        if sel:
            summary.append(f"loop closures {'on' if loops else 'off'}: {sum(x['events'] for x in sel)} catastrophic "
                           f"events on {sum(x['events'] > 0 for x in sel)} of {len(sel)} logs")
    return ("Catastrophic event: a heading change of more than 10° or a position change of more than 1 m within "
            "5 s that the reference does not have (\"ref's\": where estimate and odometry agree against the "
            "reference). Map agreement is higher-is-better; the other errors lower-is-better. "
            + "; ".join(summary) + ".\n\n"
            + _table(["log", "loops", "metric", "pipeline", "odometry", "ratio", "events", "ref's",
                      "unsupported jumps", "CPU s"], rows))


def kernels_table(entry: dict) -> str:
    r = entry["results"]
    parts = []
    if "m3500" in r:
        m = r["m3500"]
        free = m["outlier_free"]
        rows = [[row["kernel"], _f(row["ate_m"], 4), _f(row["ratio_to_free"], 3), _f(row["seconds"], 2),
                 _f(row["cpu_seconds"], 2), str(row.get("repeats", 1)),
                 _f(row.get("precision"), 3), _f(row.get("recall"), 3)] for row in m["kernels"]]
        parts.append(
            f"M3500 (Vertigo manhattan-olson) with {m['outliers']} injected loop closures (1000 random + 20 "
            f"groups of 10 local, seed 0), against its ground truth. Outlier-free L2: ATE "
            f"{free['ate_m']:.4f} m, {free['cpu_seconds']:.2f} s CPU. Times are medians over the repeats, on "
            f"one core. Precision: real loop closures among those the solution accepts as inliers; recall: "
            f"accepted among the real ones.\n\n"
            + _table(["method", "ATE (m)", "× outlier-free", "wall (s)", "CPU (s)", "repeats",
                      "precision", "recall"], rows))
    if "real" in r:
        parts.append(real_kernels_table(r["real"]))
    for name, c in r.get("curves", {}).items():
        rows = [[k] + [_f(v, 3) for v in ys] for k, ys in c["ate"].items()]
        parts.append(f"{name}: ATE (m) against {c['ground_truth']} by number of random outliers "
                     f"(outlier-free {c['outlier_free_ate']:.3f} m).\n\n"
                     + _table(["kernel"] + [str(n) for n in c["levels"]], rows))
    return "\n\n".join(parts)


def real_kernels_table(real: dict) -> str:
    """Part 4 of benchmarks/kernels.py: every method on graphs with real or realistic wrong loop closures."""
    methods, graphs = real["methods"], real["graphs"]
    rows = [[name, g["truth"], _f(g["reference_ate_m"], 3)] + [
        f"{g['ate'][m]:.4g} [{g['ratio'][m]:.3g}] {g['seconds'][m]:.2f} s" for m in methods] for name, g in graphs.items()]
    rows.append(["median ratio", "", ""] + [f"{real['median_ratio'][m]:.3g}" for m in methods])
    checks = "\n".join(f"- {'PASS' if v['ok'] else 'FAIL'} {k}: " + ", ".join(
        f"{a} {b:.3g}" if isinstance(b, float) else f"{a} {b}" for a, b in v.items() if a not in ("ok", "per_graph"))
        for k, v in real["checks"].items())
    speed = real["checks"].get("ours_no_slower_than_2x_fastest_good", {}).get("per_graph", {})
    speed_line = "; ".join(f"{n} {v['ratio']:.2f}× {v['fastest_good']}" for n, v in speed.items()) or "–"
    return ("Graphs with real or realistic wrong loop closures (issue 19): ATE (m) [ratio to the best method "
            "on that graph] and seconds per method, one core. Reference ATE: outlier-free L2 for injected "
            "graphs, odometry alone for graphs as given and for M3500's odometry without its loop closures. "
            "\"free opt.\": scored against the outlier-free L2 optimum (no ground truth), where the best "
            "ATE is near 0 and ratios are large for millimetres.\n\n"
            + _table(["graph", "truth", "ref ATE"] + methods, rows)
            + f"\n\nChecks of the issue, our method = verified:\n\n{checks}\n\nOur time over the fastest "
            f"method within 1.1× of the best: {speed_line}.")


def reading_table(entry: dict) -> str:
    r = entry["results"]
    b, c = r["bag"], r["carmen"]
    n = b["scans"]
    rows = [[f"`read_scans` on {b['name']} (scans + odometry interpolated)", f"{n / b['read_scans_s']:.0f}", "1.00"],
            ["`rosbags`, deserialising /scan + /odom (baseline)", f"{n / b['rosbags_deserialize_s']:.0f}",
             f"{b['read_scans_s'] / b['rosbags_deserialize_s']:.2f}"],
            ["`rosbags`, raw bytes only (floor)", f"{n / b['rosbags_raw_s']:.0f}",
             f"{b['read_scans_s'] / b['rosbags_raw_s']:.2f}"],
            [f"`read_scans` on {c['name']} (CARMEN)", f"{c['scans'] / c['read_scans_s']:.0f}", ""]]
    return (f"Largest bag {b['name']} ({b['mb']:.1f} MB, {n} scans), largest CARMEN log {c['name']} "
            f"({c['scans']} scans); median of {r['repeats']} interleaved run(s). The last column is "
            f"`read_scans`' time over the row's time (< 1: `read_scans` is faster).\n\n"
            + _table(["reader", "scans/s", "read_scans time / this"], rows))


def calibrate_table(entry: dict) -> str:
    r = entry["results"]
    rows = []
    for row in r["logs"]:
        stored = next((p["drift_m"] for p in row["curve"] if abs(p["scale"] - 1.0) < 1e-9), None)
        lowest = min(p["drift_m"] for p in row["curve"])
        rows.append([row["log"], f"{row['configured_deg']:.5f}",
                     f"{row['estimate_deg']:.5f}" + (" (edge of the grid)" if row["at_edge"] else ""),
                     "" if row["known_deg"] is None else f"{row['known_deg']:.5f}",
                     f"{_f(stored, 3)} / {lowest:.3f}", f"{row['drift_ratio']:.2f}×",
                     ", ".join(f"{d:.5f}" for d in row["minima_deg"]), f"{row['span_s']:.0f}", f"{row['wall_s']:.0f}"])
    return ("Beam spacing in degrees; drift is the odometry-only run's mean translation error over windows of "
            "the given span against the loop-closed reference run (no ground truth).\n\n"
            + _table(["log", "stored", "estimate", "known", "drift stored / lowest (m)", "ratio",
                      "local minima", "window (s)", "wall (s)"], rows))


def sessions_table(entry: dict) -> str:
    r = entry["results"]
    split = [[name, str(c["scans"]), "yes" if c["same_stamps"] else "no", f"{c['max_translation_m']:.1e}",
              f"{c['max_rotation_deg']:.1e}"] for name, c in r["split"].items()]
    rows = []
    for name, c in r["sessions"].items():
        both = c.get("sessions")
        cross = ((c.get("joint_graph") or {}).get("cross_session_loops") or {}).get("between_sessions")
        rows.append([name, "yes" if all(c["sessions_linked"]) else "no",
                     f"{len(c['link']['matches'])} / {c['link']['queries_tried']}",
                     "-" if cross is None else str(cross), _f(c["single"]["ate_rmse_m"], 4),
                     _f(both and both["ate_rmse_m"], 4), _f(c.get("ratio"), 2)])
    return ("A log split in two files at half its duration and run as `rsm-graph run A B`, against the whole "
            "log: the largest difference of any scan pose.\n\n"
            + _table(["log", "scans", "same stamps", "max translation (m)", "max rotation (deg)"], split)
            + "\n\nA simulated route cut at a waypoint into two sessions 10 minutes apart, the second with its "
              "odometry restarted at zero, linked by the global place search; ATE (one rigid alignment of all "
              "poses) against the whole route run as one session in the same run.\n\n"
            + _table(["world/seed", "linked", "agreeing matches / queries", "loop edges between sessions",
                      "ATE one session (m)",
                      "ATE two sessions (m)", "ratio"], rows))


def uncertainty_table(entry: dict) -> str:
    r = entry["results"]
    methods = list(r["summary"])
    relative = all("relative_nees_median" in c for c in r["cases"].values())
    rows = []
    for name, c in r["cases"].items():
        m = [c["methods"][k] for k in methods]
        rows.append([name, str(c["keyframes"]), str(c["loop_closures"]), _f(c["ate_keyframes_m"], 3),
                     f"**{m[0]['nees_median']:.2f}** ({m[0]['position_nees_median']:.2f}, "
                     f"{m[0]['heading_nees_median']:.2f})", f"{100 * m[0]['share_over_chi2_95']:.1f} %",
                     _f(m[1]["nees_median"], 2),
                     f"{_f(c['standardized_residual_median']['loop'], 2)} / "
                     f"{_f(c['standardized_residual_median']['match'], 2)}"]
                    + ([" / ".join(f"{v:.2f}" for v in c["relative_nees_median"].values())] if relative else []))
    lo, hi = r["bar"]
    spans = list(next(iter(r["cases"].values())).get("relative_nees_median", {}))
    inside = sum(lo <= c["methods"][methods[0]]["nees_median"] <= hi for c in r["cases"].values())
    return (f"Keyframe NEES against the simulator's ground truth (χ²(3) if the covariances are honest: median "
            f"2.37, 5 % above 7.81); bar: a median within [{lo:g}, {hi:g}], met by {inside} of {len(r['cases'])} "
            f"logs. Baseline in the same run: {methods[1]}. The last column needs no ground truth.\n\n"
            + _table(["log", "keyframes", "kept loops", "keyframe ATE (m)", "NEES median (position, heading)",
                      "NEES > χ²95", f"NEES median, {methods[1]}", "standardised residual χ² median, loops / "
                      "matches"] + ([f"relative-pose NEES median over {' / '.join(spans)} keyframes"]
                                    if relative else []), rows))


def frontend_table(entry: dict) -> str:
    r = entry["results"]
    rows = [[part, label, f"{100 * row['success']:.1f} %", f"{len(row['failed'])} of {row['pairs']}"]
            for part in ("main", "heldout") for label, row in r.get(part, {}).items()]
    before = f" Row `before`: the default with {r['before']} restored." if r.get("before") else ""
    return ("Success = < 5 cm and < 1° from the truth; main = section 2's ray-cast pairs, heldout = section 2b "
            f"(disjoint seeds, sensor varied per pair).{before}\n\n"
            + _table(["set", "config", "success", "failed"], rows))


def loop_search_table(entry: dict) -> str:
    r = entry["results"]
    parts = []
    if r.get("scenes"):
        rows = [[x["scene"], f"{x['window_m']:.1f}", f"{x['coarse_to_fine_ms']:.1f}", f"{x['branch_bound_ms']:.1f}",
                 f"{x['grids_ms']:.1f}", f"{x['coarse_to_fine_err_m']:.3f}", f"{x['branch_bound_err_m']:.3f}"]
                for x in r["scenes"]]
        parts.append("One search on a simulated scan pair from a guess 1 m and 8° off (±20° in heading), median CPU "
                     "per search; branch and bound without building its grids (a target searched again reuses "
                     "them), whose own build is shown apart.\n\n"
                     + _table(["scene", "window ±m", "coarse_to_fine ms", "branch_bound ms", "grids ms",
                               "coarse_to_fine error m", "branch_bound error m"], rows))
    if r.get("rows"):
        rows = [[x["log"], x["search"], f"{x['loop_wall_s']:.1f}", f"{x['loop_cpu_s']:.1f}", f"{x['run_cpu_s']:.1f}",
                 str(x["tried"]), str(x["loops"]), f"{x['trans_mean_m']:.4f}", f"{x['rot_mean_deg']:.3f}"]
                for x in r["rows"]]
        parts.append("The whole pipeline on the bag, one worker; medians of the repeats. CPU is this process's.\n\n"
                     + _table(["log", "search", "loop-closure wall s", "loop-closure CPU s", "run CPU s", "tried",
                               "loops", "trans m", "rot deg"], rows))
    w = r.get("workers")
    if w:
        rows = [[w["log"], str(x["workers"]), f"{x['wall_s']:.1f}", f"{x['cpu_s']:.1f}", f"{x['loop_wall_s']:.1f}"]
                for x in w["runs"]]
        parts.append(f"Workers on {w['log']}: 2 workers {w['speedup_wall']:.2f}× the speed of 1 in wall time (bar "
                     f"1.6×); outputs identical: {'yes' if w['identical'] else 'NO'}. CPU includes the helpers'; "
                     "the machine was shared, so wall times include waiting for a core.\n\n"
                     + _table(["log", "workers", "wall s", "CPU s", "loop-closure wall s"], rows))
    return "\n\n".join(parts)


def speed_table(entry: dict) -> str:
    r = entry["results"]
    logs = [(name, out) for name, out in r["bags"].items()] + [(f"dense floor {m} min", out)
                                                             for m, out in r["curve"].items() if isinstance(out, dict) and "new" in out]
    if isinstance(r.get("dense"), dict) and "new" in r["dense"]:
        logs.append((f"dense floor {r['dense']['new']['duration_s'] / 60:.0f} min (the dense log)", r["dense"]))
    rows = []
    for name, out in logs:
        for variant in ("baseline", "new"):
            row = out[variant]
            rows.append([name, variant, f"{row['trans_m']:.4f}", f"{row['rot_deg']:.3f}", str(row["loops"]),
                         f"{row['stage_cpu_s']['matching']:.1f}", f"{row['stage_cpu_s']['optimization']:.1f}",
                         f"{row['cpu_s']:.1f}", f"{row['x_real']:.0f}×"])
    return ("CPU seconds of one process; baseline: batch re-optimisations (`loop_closure.reoptimizer: lm`).\n\n"
            + _table(["log", "variant", "translation (m)", "rotation (°)", "loops", "matching CPU (s)",
                      "optimisation CPU (s)", "CPU (s)", "× real time"], rows))


TABLES = {"uncertainty": uncertainty_table, "demo": demo_table, "radish": radish_table,
          "generalization": generalization_table, "kernels": kernels_table, "reading": reading_table,
          "calibrate": calibrate_table, "sessions": sessions_table, "frontend": frontend_table,
          "loop_search": loop_search_table, "speed": speed_table, "speed_long": speed_table}


def section(name: str, entry: dict) -> str:
    return f"{_provenance(entry, name)}\n\n{TABLES[name](entry)}"


# ------------------------------------------------------------------------------------------ README lines

def kernels_headline(results: dict[str, dict]) -> list[list[str]]:
    """The README rows of benchmarks/kernels.py: the M3500 table and / or the real-graph table."""
    rows, e = [], results.get("kernels")
    if e is None:
        return rows
    if "m3500" in e["results"]:
        m = e["results"]["m3500"]
        by = {row["kernel"]: row for row in m["kernels"]}
        # the benchmark's own baseline: the fastest plain kernel within 2 % of the outlier-free ATE
        plain = [r for r in m["kernels"] if not r["kernel"].startswith(("screened", "gnc"))
                 and r["ratio_to_free"] <= 1.02]
        shown = [k for k in ("screened",) if k in by]
        if plain:
            shown.append(min(plain, key=lambda r: r["cpu_seconds"])["kernel"])
        shown += [k for k in ("dcs", "none") if k in by and k not in shown]
        rows.append([f"M3500 with {m['outliers']} wrong loop closures: ATE (outlier-free L2 "
                     f"{m['outlier_free']['ate_m']:.4f} m) and CPU time",
                     ", ".join(f"{k} {by[k]['ate_m']:.4f} m in {by[k]['cpu_seconds']:.1f} s" for k in shown),
                     _command(e, "kernels")])
    if "real" in e["results"]:
        real = e["results"]["real"]
        med = real["median_ratio"]
        rows.append([f"kernel lab, {len(real['graphs'])} graphs with real or realistic wrong loop closures: median "
                     f"ratio to the best method's ATE", ", ".join(f"{m} {med[m]:.3g}" for m in real["methods"])
                     + f" (lowest: {min(med, key=med.get)})", _command(e, "kernels")])
    return rows


def headline(results: dict[str, dict]) -> str:
    """The README's short results table: one line per headline figure, each with its command."""
    rows = []
    if "demo" in results:
        e = results["demo"]
        m, n = e["results"]["median"], len(e["results"]["rows"])
        rows.append([f"simulated warehouse, seeds 1–{n}: median ATE, robust default vs plain pipeline",
                     f"{m['ate_robust']:.4f} m vs {m['ate_l2']:.4f} m (median ratio {m['ratio']:.0f}×, lowest "
                     f"{e['results']['min_ratio']:.0f}×); dynamic points precision {m['precision']:.2f}, recall "
                     f"{m['recall']:.2f}", _command(e, "demo")])
    if "radish" in results:
        e = results["radish"]
        r = e["results"]
        for variant, bar_key, what in (
                ("full", "cartographer_m", "Freiburg bags ({logs}): relation error of the full pipeline vs "
                                           "Cartographer"),
                ("odometry-only", "kummerle_scan_matching_m", "the same, loop closures off, vs Kümmerle's scan "
                                                              "matching")):
            got = [row for row in r["rows"] if row["variant"] == variant]
            if not got:
                continue
            result = (" / ".join(f"{row['trans_mean_m']:.4f}" for row in got) + " m vs "
                      + " / ".join(f"{r['published'][row['log']][bar_key]}" for row in got) + " m")
            if variant == "full":
                result += "; " + " / ".join(f"{row['duration_s'] / row['cpu_s']:.0f}×" for row in got) + \
                    " faster than real time on one core"
            rows.append([what.format(logs=", ".join(row["log"] for row in got)), result, _command(e, "radish")])
    if "generalization" in results:
        e = results["generalization"]
        rr = e["results"]["rows"]
        on = [x for x in rr if x["loops"]]
        off = [x for x in rr if not x["loops"]]
        rows.append([f"generalization: {len(on)} logs (Freiburg bags, SLAM-corrected logs with simulated odometry, "
                     f"crowd worlds, CMU Wean, a ROS 2 Neato bag), loops on / off: catastrophic events",
                     f"{sum(x['events'] for x in on)} / {sum(x['events'] for x in off)} events on "
                     f"{sum(x['events'] > 0 for x in on)} / {sum(x['events'] > 0 for x in off)} logs",
                     _command(e, "generalization")])
    rows += kernels_headline(results)
    if "reading" in results:
        e = results["reading"]
        b = e["results"]["bag"]
        rows.append([f"reading the largest bag ({b['name']})",
                     f"{b['scans'] / b['read_scans_s']:.0f} scans/s with odometry interpolated: "
                     f"{b['read_scans_s'] / b['rosbags_deserialize_s']:.2f}× the time of a plain `rosbags` loop "
                     f"that only deserialises the scans and odometry", _command(e, "reading")])
    if "calibrate" in results:
        e = results["calibrate"]
        rows.append(["beam-spacing self-calibration (`rsm-graph calibrate`), estimate vs stored", "; ".join(
            f"{row['log']} {row['estimate_deg']:.5f}° vs {row['configured_deg']:.5f}°"
            + (f" (known {row['known_deg']:g}°)" if row["known_deg"] is not None else "")
            for row in e["results"]["logs"]), _command(e, "calibrate")])
    return _table(["what", "result", "command"], rows)


# ------------------------------------------------------------------------------------------- rewriting

def render(text: str, results: dict[str, dict], where: str = "document") -> str:
    """``text`` with every ``bench:`` section replaced by its rendering from ``results``."""
    def body(m: re.Match) -> str:
        name = m.group(1)
        if name == "headline":
            content = headline(results)
        elif name in TABLES:
            if name not in results:
                raise DocsError(f"{where}: section bench:{name} has no results file benchmarks/results/{name}.json")
            content = section(name, results[name])
        else:
            raise DocsError(f"{where}: unknown section bench:{name} (known: headline, {', '.join(TABLES)})")
        return f"<!-- bench:{name}:start -->\n{content}\n<!-- bench:{name}:end -->"

    return MARKER.sub(body, text)


def sections_in(text: str) -> list[str]:
    return [m.group(1) for m in MARKER.finditer(text)]


def check_coverage(results: dict[str, dict], texts: dict[str, str]) -> None:
    """Every results file is shown somewhere, and only benchmarks the generator knows have files."""
    shown = {name for t in texts.values() for name in sections_in(t)}
    for name in results:
        if name not in TABLES:
            raise DocsError(f"benchmarks/results/{name}.json: no table for benchmark {name!r} in make_docs.py")
        if name not in shown:
            raise DocsError(f"benchmarks/results/{name}.json is not shown: add a bench:{name} section to docs")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare; exit 1 if a table is stale")
    args = ap.parse_args(argv)
    try:
        results = load_results()
        texts = {str(p.relative_to(REPO)): p.read_text(encoding="utf-8") for p in TARGETS}
        check_coverage(results, texts)
        new = {where: render(t, results, where) for where, t in texts.items()}
    except DocsError as exc:
        print(f"make_docs: {exc}", file=sys.stderr)
        return 2
    stale = [w for w in texts if new[w] != texts[w]]
    if args.check:
        for w in stale:
            print(f"make_docs: {w} is stale: run .venv/bin/python benchmarks/make_docs.py", file=sys.stderr)
        return 1 if stale else 0
    sys.path.insert(0, str(REPO))
    from rsm_graph.atomic import write_text

    for w in stale:
        write_text(REPO / w, new[w])
        print(f"rewrote {w}")
    if not stale:
        print("the tables are up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
