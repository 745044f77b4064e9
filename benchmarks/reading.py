"""Reading speed: scans per second of `read_scans` on the largest bag, against plain `rosbags` loops over
the same bag measured in the same run.

Baselines: (1) rosbags alone, deserializing every /scan and /odom message (what a user writes without
rsm_graph; it does not even interpolate odometry), (2) rosbags reading the raw bytes only (decompression
and indexing, no decoding: a floor no reader can beat). Also: the largest CARMEN log.

    .venv/bin/python benchmarks/reading.py [--quick] [--json benchmarks/results/reading.json]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Timer, median, shared_data, write_json  # noqa: E402


def rsm_read(path):
    from rsm_graph import read_scans

    n = 0
    for _scan in read_scans(path):
        n += 1
    return n


def rosbags_loop(path, decode=True):
    from rosbags.highlevel import AnyReader

    n = 0
    with AnyReader([path]) as r:
        conns = [c for c in r.connections if c.msgtype in ("sensor_msgs/msg/LaserScan", "nav_msgs/msg/Odometry")]
        for c, _t, raw in r.messages(connections=conns):
            if decode:
                r.deserialize(raw, c.msgtype)
            n += c.msgtype.endswith("LaserScan")
    return n


def rosbags_raw(path):
    return rosbags_loop(path, decode=False)


def bench_interleaved(fns, path, repeats):
    """Median seconds per function; the runs alternate so that load from other processes hits all alike."""
    for fn in fns:
        fn(path)  # warm-up: imports, typestores and the page cache are not what is measured
    times = [[] for _ in fns]
    n = 0
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            with Timer() as t:
                n = fn(path)
            times[k].append(t.seconds)
    return n, [median(ts) for ts in times]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repetition instead of five")
    ap.add_argument("--json", metavar="PATH", help="also write the timings to PATH")
    args = ap.parse_args()
    repeats = 1 if args.quick else 5
    data = shared_data()
    bags = sorted((data / "radish").glob("*/*.bag"), key=lambda p: p.stat().st_size)
    bag = bags[-1]
    logs = sorted(list((data / "radish").glob("*/*.clf.gz")) + list((data / "radish-corrected").glob("*.gz")),
                  key=lambda p: p.stat().st_size)
    log = logs[-1]
    print(f"largest bag: {bag.name} ({bag.stat().st_size / 1e6:.1f} MB); median of {repeats} run(s)")
    n, (t_rsm, t_des, t_raw) = bench_interleaved([rsm_read, rosbags_loop, rosbags_raw], bag, repeats)
    print(f"  read_scans (scans + odometry interpolated)  {n / t_rsm:8.0f} scans/s  ({t_rsm:.3f} s)")
    print(f"  rosbags deserialize /scan + /odom           {n / t_des:8.0f} scans/s  ({t_des:.3f} s)")
    print(f"  rosbags raw bytes only (floor)              {n / t_raw:8.0f} scans/s  ({t_raw:.3f} s)")
    print(f"  read_scans time / rosbags-deserialize time: {t_rsm / t_des:.2f}  "
          f"(< 1: read_scans is faster); / raw floor: {t_rsm / t_raw:.2f}")
    n_bag = n
    n, (t_log,) = bench_interleaved([rsm_read], log, repeats)
    print(f"largest CARMEN log: {log.name}: {n / t_log:.0f} scans/s ({n} scans, {t_log:.3f} s)")
    if args.json:
        write_json(args.json, "reading", {
            "repeats": repeats,
            "bag": {"name": bag.name, "mb": bag.stat().st_size / 1e6, "scans": n_bag, "read_scans_s": t_rsm,
                    "rosbags_deserialize_s": t_des, "rosbags_raw_s": t_raw},
            "carmen": {"name": log.name, "scans": n, "read_scans_s": t_log}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
