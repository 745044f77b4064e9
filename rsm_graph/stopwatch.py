"""Time per pipeline stage, both wall-clock and CPU (this process): the report's ``timings_s`` and
``cpu_s``. Wall time grows when other jobs share the machine; CPU time is what the run itself cost."""
from __future__ import annotations

import time
from dataclasses import dataclass, field


def now() -> tuple[float, float]:
    """(wall, CPU) clock readings, for :meth:`Stopwatch.add`."""
    return time.perf_counter(), time.process_time()


@dataclass
class Stopwatch:
    wall: dict = field(default_factory=dict)  # stage → seconds
    cpu: dict = field(default_factory=dict)

    def add(self, stage: str, start: tuple[float, float]) -> None:
        """Add the time since ``start`` (from :func:`now`) to ``stage``."""
        w, c = now()
        self.wall[stage] = self.wall.get(stage, 0.0) + w - start[0]
        self.cpu[stage] = self.cpu.get(stage, 0.0) + c - start[1]

    def get(self, stage: str) -> tuple[float, float]:
        return self.wall.get(stage, 0.0), self.cpu.get(stage, 0.0)
