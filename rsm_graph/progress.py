"""A small progress bar for long runs (stderr; rate and ETA; silent when stderr is not a terminal
unless forced, so logs and tests stay clean)."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int | None, label: str = "", unit: str = "scans", stream=None,
                 enabled: bool | None = None, min_interval: float = 0.2):
        self.total = total
        self.label = label
        self.unit = unit
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.count = 0
        self.start = time.perf_counter()
        self._last = 0.0
        self._width = 0
        self.min_interval = min_interval

    def update(self, n: int = 1) -> None:
        self.count += n
        now = time.perf_counter()
        if self.enabled and (now - self._last >= self.min_interval):
            self._last = now
            self._draw(now)

    def _draw(self, now: float, final: bool = False) -> None:
        elapsed = max(now - self.start, 1e-9)
        rate = self.count / elapsed
        if self.total:
            frac = min(self.count / self.total, 1.0)
            width = 28
            bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
            eta = (self.total - self.count) / rate if rate > 0 else float("inf")
            eta_s = "done" if final else (f"ETA {eta:5.0f}s" if eta != float("inf") else "ETA   ?")
            text = (f"\r{self.label} [{bar}] {self.count}/{self.total} {self.unit} "
                    f"{rate:6.1f} {self.unit}/s {eta_s}")
        else:
            text = f"\r{self.label} {self.count} {self.unit} {rate:6.1f} {self.unit}/s"
        # pad to the previous line's length: "\r" alone leaves the tail of a longer line ("done     0s")
        self.stream.write(text.ljust(self._width))
        self._width = len(text)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.perf_counter(), final=True)
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
