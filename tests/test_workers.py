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


def _bad_input(_):
    from rsm_graph.errors import InputError

    raise InputError("log.clf", "bad number 'x'", line=7)


def test_an_input_error_in_a_worker_reaches_the_parent_as_itself():
    import pickle

    import pytest

    from rsm_graph.errors import InputError

    err = pickle.loads(pickle.dumps(InputError("a.bag", "truncated", line=3, what="message")))
    assert str(err) == "a.bag (message 3): truncated" and err.line == 3 and err.reason == "truncated"
    pool = spawn_pool(1)
    try:
        with pytest.raises(InputError, match=r"^log.clf:7: bad number 'x'$"):
            pool.map(_bad_input, range(1))
    finally:
        pool.terminate()
        pool.join()
