"""Worker pools leave Ctrl-C to the parent (which terminates them), so no worker prints a traceback."""
from __future__ import annotations

import signal

from rsm_graph.workers import spawn_pool


def _sigint_handler(_):
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_spawned_workers_ignore_ctrl_c():
    pool = spawn_pool(2)
    try:
        assert pool.map(_sigint_handler, range(2)) == [True, True]
    finally:
        pool.terminate()
        pool.join()
    assert signal.getsignal(signal.SIGINT) != signal.SIG_IGN  # the parent still gets it
