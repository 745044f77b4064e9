"""Worker processes for running pipelines side by side (demo baseline, calibration grid)."""
from __future__ import annotations

import multiprocessing
import signal


def _ignore_interrupt() -> None:
    # Ctrl-C reaches the whole process group: the parent turns it into a clean exit and terminates the
    # pool, so a worker must not die of it first, printing its own traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def spawn_pool(processes: int):
    """A spawn-context Pool whose workers leave Ctrl-C to the parent. Close it with terminate() + join()
    in a ``finally``, so that an error or Ctrl-C does not wait for the running tasks."""
    return multiprocessing.get_context("spawn").Pool(processes, initializer=_ignore_interrupt)
