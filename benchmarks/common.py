"""Helpers shared by the benchmarks: where the real data is, how to summarise timings, and the JSON
results file that `benchmarks/make_docs.py` turns into the tables of docs/benchmarks.md."""
from __future__ import annotations

import json
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_data() -> Path:
    if not (SHARED_DATA / "README.md").exists():
        sys.exit(f"benchmark needs the real data at {SHARED_DATA}")
    return SHARED_DATA


def median(xs):
    return statistics.median(xs) if xs else float("nan")


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
        return False


#: what a measurement depends on: a change elsewhere (docs, results, the docs generator) leaves it "clean"
CODE_PATHS = ("rsm_graph", "benchmarks/*.py", ":(exclude)benchmarks/make_docs.py", "configs", "data",
              "pyproject.toml")


def _commit() -> str | None:
    """HEAD's short hash, with "-dirty" when the code that ran differs from it."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, timeout=10)
        status = subprocess.run(["git", "status", "--porcelain", "--", *CODE_PATHS], cwd=REPO,
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return head.stdout.strip() + ("-dirty" if status.stdout.strip() else "")


def write_json(path: str | Path, benchmark: str, results: dict) -> None:
    """Write a benchmark's results atomically, with what produced them: the command line as typed
    (``.venv/bin/python benchmarks/NAME.py ...``) and the commit of the tree that ran it."""
    from rsm_graph.atomic import write_text

    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(REPO)
    except ValueError:
        pass
    doc = {"benchmark": benchmark, "command": shlex.join([".venv/bin/python", str(script), *sys.argv[1:]]),
           "commit": _commit(), "results": results}
    write_text(path, json.dumps(doc, indent=1, ensure_ascii=False, default=float) + "\n")
    print(f"results: {path}")
