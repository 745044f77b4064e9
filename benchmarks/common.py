"""Helpers shared by the benchmarks: where the real data is, and how to summarise timings."""
from __future__ import annotations

import statistics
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
