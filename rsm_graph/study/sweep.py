"""Batch sweeps on Dask distributed: graphs (or pipeline runs on logs) × methods × outlier levels × seeds.

Every cell is a plain dict of paths and strings, and every result a plain dict of numbers, so tasks never
ship GTSAM objects and a cell can run on any worker that sees the same files. Results stream in as cells
finish: after each one the CSV and JSON tables are rewritten atomically, so they are complete at every
moment, and a re-run reads them back and skips the cells that finished (failed cells are retried).

A sweep file (YAML)::

    graphs:                       # pose graphs, paths relative to the sweep file
      - {path: m3500.g2o, ground_truth: m3500_gt.dat, name: M3500}
    logs:                         # optional: run the pipeline on each log × pipeline config first
      - {path: aces.clf, name: aces}
    pipeline_configs: [null]      # null = the default pipeline config
    kernels: [none, dcs, screened]
    outliers: ["none", "random:500", "random:1000,local-group:200", "random:10%", "aliasing:200"]
    seeds: [0, 1]
    group_size: 10
    window: 50
    spacing: 5                    # aliasing groups: poses between their edges
    output: sweep_results         # folder for results.csv / results.json (default: next to the file)
"""
from __future__ import annotations

import csv
import io
import json
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import write_json, write_text
from ..config import from_dict, load_yaml
from ..errors import ConfigError

COLUMNS = ("key", "status", "graph", "kernel", "outliers", "seed", "ate_m", "ate_outlier_free_m", "seconds",
           "iterations", "precision", "recall", "outliers_accepted", "inliers_rejected", "n_outliers", "error")


@dataclass(frozen=True)
class GraphEntry:
    path: str = field(metadata=dict(help="pose graph file (g2o / TORO / iSAM)"))
    ground_truth: str | None = field(default=None, metadata=dict(help="ground-truth file (optional)"))
    name: str | None = field(default=None, metadata=dict(help="label in the results (default: file stem)"))
    gt_stride: int = field(default=1, metadata=dict(min=1, help="ground-truth vertex k is graph vertex "
                                                                "gt_stride·k"))


@dataclass(frozen=True)
class LogEntry:
    path: str = field(metadata=dict(help="scan log for `rsm-graph run`"))
    name: str | None = field(default=None, metadata=dict(help="label in the results"))


@dataclass(frozen=True)
class SweepConfig:
    graphs: list[GraphEntry] = field(default_factory=list, metadata=dict(help="pose graphs"))
    logs: list[LogEntry] = field(default_factory=list, metadata=dict(help="logs to run the pipeline on"))
    pipeline_configs: list[str | None] = field(default_factory=lambda: [None],
                                               metadata=dict(help="pipeline config files (null: default)"))
    kernels: list[str] = field(default_factory=lambda: ["none", "dcs", "screened"],
                               metadata=dict(help="methods, as for compare-kernels --kernels"))
    outliers: list[str] = field(default_factory=lambda: ["none"],
                                metadata=dict(help="outlier levels: 'none' or MODE:COUNT[,MODE:P%...]"))
    seeds: list[int] = field(default_factory=lambda: [0], metadata=dict(help="outlier seeds"))
    group_size: int = field(default=10, metadata=dict(min=1, help="edges per outlier group"))
    window: int = field(default=50, metadata=dict(min=2, help="max |i - j| of local outliers, min |a - b| "
                                                              "of aliasing groups"))
    spacing: int = field(default=5, metadata=dict(min=1, help="poses between the edges of an aliasing group"))
    output: str | None = field(default=None, metadata=dict(help="results folder"))


def load_sweep(path) -> tuple[SweepConfig, Path]:
    """The validated sweep config, with every path made absolute relative to the sweep file."""
    from .outliers import parse_specs
    from .solve import parse_method

    path = Path(path)
    try:
        cfg = from_dict(SweepConfig, load_yaml(path), where="")
    except ConfigError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ConfigError(f"{path}: {exc}") from None
    base = path.parent.resolve()

    def rel(p):
        return None if p is None else str((base / p).resolve())

    for k in cfg.kernels:
        try:
            parse_method(k)
        except ValueError as exc:
            raise ConfigError(f"{path}: kernels: {exc}") from None
    for o in cfg.outliers:
        if o != "none":
            try:
                parse_specs(o)
            except ValueError as exc:
                raise ConfigError(f"{path}: outliers: {exc}") from None
    if not cfg.graphs and not cfg.logs:
        raise ConfigError(f"{path}: the sweep needs at least one entry under graphs or logs")
    cfg = SweepConfig(
        graphs=[GraphEntry(rel(g.path), rel(g.ground_truth), g.name or Path(g.path).name.split(".")[0],
                           g.gt_stride) for g in cfg.graphs],
        logs=[LogEntry(rel(entry.path), entry.name or Path(entry.path).name.split(".")[0]) for entry in cfg.logs],
        pipeline_configs=[rel(c) for c in cfg.pipeline_configs], kernels=cfg.kernels, outliers=cfg.outliers,
        seeds=cfg.seeds, group_size=cfg.group_size, window=cfg.window, spacing=cfg.spacing, output=cfg.output)
    out = Path(rel(cfg.output)) if cfg.output else base / f"{path.stem}_results"
    return cfg, out


def cells(cfg: SweepConfig, work_dir: Path) -> list[dict]:
    sources = [dict(source="graph", graph=g.path, ground_truth=g.ground_truth, name=g.name, gt_stride=g.gt_stride)
               for g in cfg.graphs]
    for entry in cfg.logs:
        for k, pc in enumerate(cfg.pipeline_configs):
            name = entry.name if len(cfg.pipeline_configs) == 1 else f"{entry.name}#{k}"
            sources.append(dict(source="log", log=entry.path, pipeline_config=pc, name=name,
                                run_dir=str(work_dir / "runs" / name.replace("#", "_"))))
    out = []
    for src in sources:
        for kernel in cfg.kernels:
            for level in cfg.outliers:
                for seed in (cfg.seeds if level != "none" else cfg.seeds[:1]):
                    cell = dict(src, kernel=kernel, outliers=level, seed=seed, group_size=cfg.group_size,
                                window=cfg.window, spacing=cfg.spacing)
                    cell["key"] = f"{src['name']}|{kernel}|{level}|{seed}"
                    out.append(cell)
    return out


def _graph_for(cell: dict) -> tuple[str, str | None]:
    """The graph file of a cell; for a log, the pipeline's graph.g2o (run once, then reused)."""
    if cell["source"] == "graph":
        return cell["graph"], cell.get("ground_truth")
    run_dir = Path(cell["run_dir"])
    graph = run_dir / "graph.g2o"
    if not graph.exists():
        from ..pipeline import load_config, run_pipeline, write_outputs

        result = run_pipeline(cell["log"], load_config(cell.get("pipeline_config")), progress=False)
        write_outputs(result, run_dir)
    return str(graph), None


def run_cell(cell: dict) -> dict:
    """One sweep cell → one result row (never raises: failures come back as status 'failed')."""
    row = {c: None for c in COLUMNS}
    row.update(key=cell["key"], graph=cell["name"], kernel=cell["kernel"], outliers=cell["outliers"],
               seed=cell["seed"])
    try:
        from ..io.g2o import read_graph
        from .compare import compare
        from .ground_truth import read_ground_truth, remap_ids
        from .outliers import parse_specs

        graph_path, gt_path = _graph_for(cell)
        graph = read_graph(graph_path)
        truth = read_ground_truth(gt_path) if gt_path else None
        if truth is not None and cell.get("gt_stride", 1) != 1:
            truth = remap_ids(truth, cell["gt_stride"])
        specs = [] if cell["outliers"] == "none" else parse_specs(cell["outliers"], cell["group_size"],
                                                                  cell["window"], cell.get("spacing", 5))
        rep = compare(graph, [cell["kernel"]], truth=truth, specs=specs, seed=cell["seed"])
        res = rep["kernels"][0]
        row.update(status="ok", ate_m=res["ate_m"], ate_outlier_free_m=rep.get("outlier_free", {}).get("ate_m"),
                   seconds=res["seconds"], iterations=res["iterations"], precision=res["precision"],
                   recall=res["recall"], outliers_accepted=res["outliers_accepted"],
                   inliers_rejected=res["inliers_rejected"], n_outliers=rep["outliers"]["count"])
    except Exception as exc:  # a failed cell is a result too; the sweep goes on
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        row.update(status="failed", error=f"{type(exc).__name__}: {msg}")
        row["traceback"] = traceback.format_exc(limit=3)
    return row


def read_results(out_dir: Path) -> dict[str, dict]:
    """Rows of a previous run, by key (an unreadable table counts as no previous run)."""
    p = out_dir / "results.json"
    if not p.exists():
        return {}
    try:
        rows = json.loads(p.read_text(encoding="utf-8"))["rows"]
        return {r["key"]: r for r in rows}
    except (ValueError, KeyError, TypeError):
        return {}


def write_results(out_dir: Path, rows: list[dict], total: int) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    write_text(out_dir / "results.csv", buf.getvalue())
    done = sum(r["status"] == "ok" for r in rows)
    write_json(out_dir / "results.json",
               {"cells": total, "ok": done, "failed": sum(r["status"] == "failed" for r in rows), "rows": rows},
               indent=1)


def run_sweep(cfg: SweepConfig, out_dir: Path, scheduler: str | None = None, workers: int | None = None,
              report=print) -> dict:
    """Run every unfinished cell on Dask; returns {"cells", "skipped", "ok", "failed", "out"}."""
    from distributed import Client, LocalCluster, as_completed

    all_cells = cells(cfg, out_dir)
    previous = read_results(out_dir)
    done = {k: r for k, r in previous.items() if r.get("status") == "ok"}
    todo = [c for c in all_cells if c["key"] not in done]
    rows = {c["key"]: done[c["key"]] for c in all_cells if c["key"] in done}
    report(f"sweep: {len(all_cells)} cells, {len(done)} already finished, {len(todo)} to run")
    stats = {"cells": len(all_cells), "skipped": len(all_cells) - len(todo), "ok": 0, "failed": 0,
             "out": str(out_dir)}
    if not todo:
        write_results(out_dir, list(rows.values()), len(all_cells))
        return stats
    # Cells of one log share its pipeline run: run the first cell of each log before fanning out.
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="20s")
    else:
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    try:
        first_of_log, rest = [], []
        seen = set()
        for c in todo:
            if c["source"] == "log" and c["run_dir"] not in seen:
                seen.add(c["run_dir"])
                first_of_log.append(c)
            else:
                rest.append(c)
        for batch in (first_of_log, rest):
            if not batch:
                continue
            futures = client.map(run_cell, batch, pure=False, key=[f"cell-{c['key']}" for c in batch])
            by_future = {f.key: c for f, c in zip(futures, batch)}
            for fut in as_completed(futures):
                cell = by_future[fut.key]
                try:
                    row = fut.result()
                except Exception as exc:  # the worker itself died
                    row = {c: None for c in COLUMNS}
                    row.update(key=cell["key"], status="failed", graph=cell["name"], kernel=cell["kernel"],
                               outliers=cell["outliers"], seed=cell["seed"], error=f"{type(exc).__name__}: {exc}")
                rows[row["key"]] = row
                stats[row["status"]] += 1
                report(_line(row))
                write_results(out_dir, [rows[c["key"]] for c in all_cells if c["key"] in rows], len(all_cells))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return stats


def _line(row: dict) -> str:
    if row["status"] != "ok":
        return f"  FAILED {row['key']}: {row['error']}"
    prec = "-" if row["precision"] is None else f"{row['precision']:.3f}"
    rec = "-" if row["recall"] is None else f"{row['recall']:.3f}"
    free = "-" if row["ate_outlier_free_m"] is None else f"{row['ate_outlier_free_m']:.4f}"
    return (f"  ok {row['key']}: ATE {row['ate_m']:.4f} m (outlier-free {free}), "
            f"{row['seconds']:.2f} s, precision {prec}, recall {rec}")
