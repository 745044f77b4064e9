"""`rsm-graph run --workers N`: the outputs are the same bit for bit for 1 and 2 workers (loop candidates
matched in helper processes, the log read ahead by a thread), on a stretch of the demo log with loops."""
from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from rsm_graph.cli import main as cli
from rsm_graph.io.prefetch import prefetch

SCANS = 600


@pytest.fixture(scope="module")
def demo_start(repo_root, tmp_path_factory):
    """The demo log's first SCANS scans (with its PARAM lines), as a CARMEN file outside the repo."""
    out = tmp_path_factory.mktemp("log") / "demo_start.clf"
    lines, scans = [], 0
    with gzip.open(repo_root / "data" / "demo.clf.gz", "rt") as fh:
        for line in fh:
            lines.append(line)
            scans += line.startswith("ROBOTLASER1")
            if scans == SCANS:
                break
    out.write_text("".join(lines))
    return out


def test_one_and_two_workers_write_the_same_outputs(demo_start, tmp_path):
    cfg = tmp_path / "cfg.yaml"
    # loops within the first lap: a shorter path before a revisit counts, searched at every keyframe
    # the map and every scan's labels too: their persistence test is shared with the helpers
    cfg.write_text("output:\n  png: false\ndynamics:\n  labels: true\nloop_closure:\n  min_travel: 5.0\n  every: 1\n")
    outs = {}
    for w in (1, 2):
        outs[w] = tmp_path / f"w{w}"
        assert cli(["run", str(demo_start), "--config", str(cfg), "--out", str(outs[w]), "--no-progress",
                    "--workers", str(w)]) == 0
    files = sorted(p.name for p in outs[1].iterdir())
    assert files == sorted(p.name for p in outs[2].iterdir())
    assert {"trajectory.tum", "keyframes.tum", "graph.g2o", "report.json", "map.pgm", "labels.npz"} <= set(files)
    for name in files:
        if name != "report.json":
            assert (outs[1] / name).read_bytes() == (outs[2] / name).read_bytes(), name
    reports = [json.loads((outs[w] / "report.json").read_text()) for w in (1, 2)]
    assert [r["config"].pop("workers") for r in reports] == [1, 2]   # the report says how it ran
    for r in reports:
        r.pop("timings_s"), r.pop("cpu_s")
    assert reports[0] == reports[1]
    lc = reports[0]["loop_closures"]
    assert lc["tried"] >= 4 and lc["kept"] >= 1   # the parallel path ran, and closed loops


def test_workers_must_be_positive(demo_start, tmp_path):
    assert cli(["run", str(demo_start), "--out", str(tmp_path / "o"), "--no-progress", "--workers", "0"]) == 2


def test_read_ahead_keeps_the_order_and_raises_the_readers_error_in_place():
    def items():
        yield from range(200)
        raise ValueError("line 201: bad number")

    got = []
    with pytest.raises(ValueError, match="line 201"):
        for x in prefetch(items(), ahead=8):
            got.append(x)
    assert got == list(range(200))
    assert list(prefetch(iter(range(5)))) == [0, 1, 2, 3, 4]


def test_pool_calls_give_the_results_in_order_and_the_same_labels(repo_root):
    from rsm_graph.backend.loop_workers import MatchPool
    from rsm_graph.frontend.config import PersistenceConfig
    from rsm_graph.io.scans import read_scans
    from rsm_graph.tracking.dynamics import label_scans

    pool = MatchPool(2)
    try:
        assert pool.calls([(divmod, (7, 2)), (divmod, (9, 4)), (pow, (2, 5))]) == [(3, 1), (2, 1), 32]
        scans = [s for _, s in zip(range(120), read_scans(repo_root / "data" / "demo.clf.gz"))]
        poses = np.array([s.laser_odom() for s in scans])
        one = label_scans(scans, poses, PersistenceConfig(), 4, 3, only=range(0, 120, 2))
        two = label_scans(scans, poses, PersistenceConfig(), 4, 3, only=range(0, 120, 2), calls=pool.calls)
        assert len(one) == len(two) == 60 and all(np.array_equal(a, b) for a, b in zip(one, two))
        assert sum(int(a.sum()) for a in one) > 0
    finally:
        pool.close()
