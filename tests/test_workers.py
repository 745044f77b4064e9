"""Worker pools leave Ctrl-C to the parent (which terminates them), so no worker prints a traceback."""
from __future__ import annotations

import signal

import pytest

from rsm_graph.workers import spawn_pool


def _sigint_handler(_):
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


# The test process's own SIGINT disposition comes from whoever started it: a job put in the background by
# a non-interactive shell (`make test &` in a script, some CI runners) starts with SIGINT ignored, and a
# spawned worker inherits that through exec whatever its initializer does. So the test sets the parent's
# handler itself: with Python's default handler the workers' check is the real one; with SIGINT ignored
# (a background start) it checks that spawn_pool leaves the parent's handler alone.
@pytest.mark.parametrize("parent", [signal.default_int_handler, signal.SIG_IGN],
                         ids=["foreground", "sigint-ignored"])
def test_spawned_workers_ignore_ctrl_c(parent):
    previous = signal.signal(signal.SIGINT, parent)
    try:
        pool = spawn_pool(2)
        try:
            assert pool.map(_sigint_handler, range(2)) == [True, True]
        finally:
            pool.terminate()
            pool.join()
        assert signal.getsignal(signal.SIGINT) is parent  # the parent keeps its own handler
    finally:
        signal.signal(signal.SIGINT, previous)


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
