"""`rsm-graph` command line. Each sub-command lives in ``rsm_graph/commands/<name>.py`` and provides
``HELP`` (one line), ``add_arguments(parser)`` and ``main(args) -> int``. Heavy imports happen inside
``main`` so that ``rsm-graph --help`` stays instant.

Errors the user can fix -- the project's own :class:`rsm_graph.errors.RsmError` (bad input, config,
argument or output path), and OSError from the file system (permissions, a full disk) -- are printed as
one line on stderr with a non-zero exit; Ctrl-C exits 130 without a traceback. Anything else is a bug of
rsm-graph: it is shown with its traceback (exit 1), never dressed up as a user error. Set
``RSM_GRAPH_DEBUG=1`` to see tracebacks for the user errors too.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# command name → module under rsm_graph.commands (the order is the order shown in --help)
COMMANDS = {
    "demo": "demo",
    "run": "run",
    "eval": "eval",
    "info": "info",
    "export": "export",
    "export-odometry": "export_odometry",
    "map": "map",
    "calibrate": "calibrate",
    "simulate": "simulate",
    "compare-kernels": "compare_kernels",
    "sweep": "sweep",
}


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows real defaults only: "(default: None)" / "(default: False)" on optional values and flags is noise."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="rsm-graph",
        description="Robust 2D LiDAR scan matching and GTSAM pose-graph SLAM: scan logs (CARMEN, ROS bags) "
                    "in, trajectories, pose graphs and occupancy maps out.",
        epilog="Run 'rsm-graph COMMAND --help' for a command's options.")
    parser.add_argument("--version", action="version", version=f"rsm-graph {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        try:
            module = importlib.import_module(f"rsm_graph.commands.{module_name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"rsm_graph.commands.{module_name}":
                continue
            raise
        p = sub.add_parser(name, help=module.HELP, description=getattr(module, "DESCRIPTION", module.HELP),
                           formatter_class=_HelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .errors import RsmError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_main", None):
        parser.print_help()
        return 2
    debug = os.environ.get("RSM_GRAPH_DEBUG")
    try:
        return int(args._main(args) or 0)
    except KeyboardInterrupt:
        print("rsm-graph: interrupted; no partial outputs were left behind", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # `rsm-graph info LOG | head`: the reader went away; that is not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (RsmError, OSError) as exc:
        if debug:
            raise
        code = getattr(exc, "exit_code", 2)
        if isinstance(exc, OSError) and exc.filename and not isinstance(exc, RsmError):
            msg = f"{exc.filename}: {exc.strerror or exc}"
        else:
            msg = str(exc)
        print(f"rsm-graph {args.command}: error: {msg}", file=sys.stderr)
        return code
    except Exception as exc:  # an internal bug: show where it happened
        if debug:
            raise
        import traceback

        traceback.print_exc(file=sys.stderr)
        print(f"rsm-graph {args.command}: internal error (a bug in rsm-graph, not in your input): "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
