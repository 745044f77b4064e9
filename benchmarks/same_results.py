"""Same results: the pipeline's trajectory.tum and graph.g2o on the demo log and the three Freiburg bags,
saved to a folder and compared numerically with an earlier folder (a refactoring must not change them).

    .venv/bin/python benchmarks/same_results.py --out /tmp/ref                  # save the reference
    .venv/bin/python benchmarks/same_results.py --out /tmp/now --compare /tmp/ref   # compare to it

The demo log runs with configs/default.yaml (as `rsm-graph demo` runs it for its main result), each bag with
its per-log config configs/LOG.yaml (as benchmarks/radish.py does). Bags missing from ../shared/data are
skipped with a message. report.json is saved too, and with --compare the keys in which it differs are
listed (timings and the log's path aside; informative only). With --compare, every numeric field of every line is compared and the maximum
absolute difference per file is printed; files match when their text structure (tags, ids, line count) is
the same and that maximum is at most --tol. A JSON summary goes to OUT/same_results.json.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import REPO, SHARED_DATA  # noqa: E402

FILES = ("trajectory.tum", "graph.g2o")
BAGS = ("aces", "fr079", "mit-csail")


def logs() -> list[tuple[str, Path | None, Path]]:
    """(name, log path or None when absent, config path) of every log in the check."""
    out = [("demo", REPO / "data" / "demo.clf.gz", REPO / "configs" / "default.yaml")]
    for name in BAGS:
        bag = SHARED_DATA / "radish" / name / f"{name}.orig.bag"
        per_log = REPO / "configs" / f"{name}.yaml"
        out.append((name, bag if bag.exists() else None,
                    per_log if per_log.exists() else REPO / "configs" / "default.yaml"))
    return out


def run_one(log: Path, config_path: Path, dest: Path) -> float:
    from rsm_graph.pipeline import load_config, run_pipeline, write_outputs

    t0 = time.process_time()
    result = run_pipeline(str(log), load_config(config_path), progress=False)
    seconds = time.process_time() - t0
    with tempfile.TemporaryDirectory() as tmp:
        write_outputs(result, Path(tmp) / "out")
        dest.mkdir(parents=True, exist_ok=True)
        for f in FILES + ("report.json",):
            shutil.copyfile(Path(tmp) / "out" / f, dest / f)
    return seconds


def _split(line: str) -> tuple[list[str], list[float]]:
    """Non-numeric tokens (tags) and numeric ones; integer ids count as tags (they must match exactly)."""
    tags, nums = [], []
    for tok in line.split():
        if tok.lstrip("-").isdigit():
            tags.append(tok)
            continue
        try:
            nums.append(float(tok))
        except ValueError:
            tags.append(tok)
    return tags, nums


def compare_file(a: Path, b: Path) -> dict:
    """{'max_abs_diff': float, 'structure_equal': bool, 'lines': int, 'first_mismatch': line or None}."""
    la = a.read_text().splitlines()
    lb = b.read_text().splitlines()
    worst, mismatch = 0.0, None
    same = len(la) == len(lb)
    for n, (x, y) in enumerate(zip(la, lb), 1):
        tx, nx = _split(x)
        ty, ny = _split(y)
        if tx != ty or len(nx) != len(ny):
            same = False
            mismatch = mismatch or n
            continue
        for u, v in zip(nx, ny):
            worst = max(worst, abs(u - v))
    if not same and mismatch is None:
        mismatch = min(len(la), len(lb)) + 1
    return {"max_abs_diff": worst, "structure_equal": same, "lines": len(la), "first_mismatch": mismatch}


def _flatten(x, key=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flatten(v, f"{key}.{k}" if key else str(k))
    elif isinstance(x, list):
        for n, v in enumerate(x):
            yield from _flatten(v, f"{key}[{n}]")
    else:
        yield key, x


def compare_report(a: Path, b: Path, tol: float) -> list[str]:
    """Keys of report.json whose values differ (timings and the log's path aside): informative, not part
    of the verdict (the report's layout may change in a refactoring, its numbers should not)."""
    def load(p):
        return {k: v for k, v in _flatten(json.loads(p.read_text())) if not k.startswith(("timings_s", "cpu_s")) and k != "log"}

    fa, fb = load(a), load(b)
    out = []
    for k in sorted(set(fa) | set(fb)):
        u, v = fa.get(k, "<absent>"), fb.get(k, "<absent>")
        num = all(isinstance(z, (int, float)) and not isinstance(z, bool) for z in (u, v))
        if (num and abs(u - v) > tol) or (not num and u != v):
            out.append(k)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="folder for LOG/trajectory.tum, LOG/graph.g2o")
    ap.add_argument("--compare", type=Path, metavar="REF_DIR", help="an earlier --out folder to compare with")
    ap.add_argument("--tol", type=float, default=1e-9, help="largest absolute difference that counts as same")
    ap.add_argument("--logs", default="demo," + ",".join(BAGS), help="comma list of logs to run")
    args = ap.parse_args(argv)
    wanted = args.logs.split(",")
    summary = {"tolerance": args.tol, "reference": str(args.compare) if args.compare else None, "logs": {}}
    ok = True
    for name, log, config in logs():
        if name not in wanted:
            continue
        if log is None:
            print(f"{name:10s} skipped: {SHARED_DATA / 'radish' / name} not found")
            summary["logs"][name] = {"skipped": True}
            continue
        seconds = run_one(log, config, args.out / name)
        entry = {"log": str(log), "config": str(config.relative_to(REPO)), "cpu_s": round(seconds, 1)}
        line = f"{name:10s} {seconds:6.1f} s cpu"
        if args.compare:
            for f in FILES:
                ref = args.compare / name / f
                if not ref.exists():
                    entry[f] = {"missing_reference": str(ref)}
                    line += f"  {f}: no reference"
                    ok = False
                    continue
                c = compare_file(args.out / name / f, ref)
                c["same"] = c["structure_equal"] and c["max_abs_diff"] <= args.tol
                ok &= c["same"]
                entry[f] = c
                line += (f"  {f}: max |diff| {c['max_abs_diff']:.3g}"
                         + ("" if c["structure_equal"] else f" (structure differs at line {c['first_mismatch']})")
                         + (" same" if c["same"] else " DIFFERENT"))
            ref = args.compare / name / "report.json"
            if ref.exists():
                diff = compare_report(args.out / name / "report.json", ref, args.tol)
                entry["report_json_keys_differing"] = diff
                line += f"  report.json: {len(diff)} keys differ" + (f" {diff[:6]}" if diff else "")
        summary["logs"][name] = entry
        print(line, flush=True)
    if args.compare:
        summary["all_same"] = ok
        print("all same" if ok else "DIFFERENCES FOUND", f"(tolerance {args.tol:g})")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "same_results.json").write_text(json.dumps(summary, indent=2) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
