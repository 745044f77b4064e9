"""`rsm-graph sweep`: a grid of kernel-study cells run in parallel on Dask distributed."""
from __future__ import annotations

HELP = "run a grid of graphs/logs × kernels × outlier levels × seeds on Dask (resumable)"
DESCRIPTION = (
    "Reads SWEEP.yaml (graphs, logs, pipeline_configs, kernels, outliers, seeds, group_size, window, output; "
    "see rsm_graph/study/sweep.py) and runs every cell on a Dask LocalCluster, or on an existing cluster "
    "with --scheduler. Results stream into OUTPUT/results.csv and results.json, rewritten atomically after "
    "every cell; a failed cell is reported and the rest go on; re-running skips finished cells.")


def add_arguments(parser) -> None:
    parser.add_argument("sweep", metavar="SWEEP.yaml", help="the grid: graphs/logs, kernels, outlier levels, seeds")
    parser.add_argument("--scheduler", metavar="tcp://HOST:8786", help="existing Dask scheduler")
    parser.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    parser.add_argument("--out", metavar="DIR", help="results folder (overrides 'output' in the file)")


def require_dask() -> None:
    """Dask is an optional dependency (only this command uses it): a clear line when it is missing."""
    import importlib.util

    from ..errors import RsmError

    if importlib.util.find_spec("distributed") is None or importlib.util.find_spec("dask") is None:
        raise RsmError("sweep runs its cells on Dask, which is not installed; install it with: "
                       "pip install 'rsm-graph[sweep]'")


def main(args) -> int:
    import sys
    from pathlib import Path

    from ..atomic import check_output_location
    from ..errors import RsmError
    from ..study.sweep import load_sweep, run_sweep

    if args.workers < 1:
        raise RsmError("--workers must be >= 1")
    require_dask()
    cfg, out = load_sweep(args.sweep)
    if args.out:
        out = Path(args.out)
    if not out.is_dir():
        check_output_location(out)  # a results folder that cannot be made fails before the first cell
    try:
        stats = run_sweep(cfg, out, scheduler=args.scheduler, workers=args.workers,
                          report=lambda s: print(s, flush=True))
    except OSError as exc:
        if args.scheduler:
            raise RsmError(f"cannot reach the Dask scheduler at {args.scheduler}: {exc}") from None
        raise
    print(f"sweep: {stats['ok']} ok, {stats['failed']} failed, {stats['skipped']} skipped; results in "
          f"{stats['out']}/results.csv")
    if stats["failed"]:
        print(f"sweep: {stats['failed']} cell(s) failed; see the 'error' column", file=sys.stderr)
        return 1
    return 0
