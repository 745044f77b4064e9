"""Read ahead: a thread iterates a scan reader while the caller works on the scans already read.

Decompression (bz2 chunks of a bag, gzip of a CARMEN log) and file reads release the GIL, so they
overlap the pipeline's own work on a second core. The scans come out in the reader's order, unchanged,
and an error the reader raises is raised by the consumer at the same point of the stream.
"""
from __future__ import annotations

import queue
import threading
from typing import Iterable, Iterator

_DONE = object()


class _Failed:
    def __init__(self, exc: BaseException):
        self.exc = exc


def prefetch(items: Iterable, ahead: int = 64) -> Iterator:
    """The items of ``items``, read by a background thread up to ``ahead`` items in advance."""
    q: queue.Queue = queue.Queue(maxsize=ahead)
    stop = threading.Event()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def run():
        try:
            for item in items:
                if not put(item):
                    return
            put(_DONE)
        except BaseException as exc:  # handed to the consumer, raised there
            put(_Failed(exc))

    thread = threading.Thread(target=run, name="rsm-graph read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            item = q.get()
            if item is _DONE:
                return
            if isinstance(item, _Failed):
                raise item.exc
            yield item
    finally:
        stop.set()
        thread.join(timeout=5)
