"""`rsm-graph compare-kernels`: robust kernels on one pose graph with injected wrong loop closures."""
from __future__ import annotations

HELP = "compare robust kernels / GNC / our screened method on a 2D pose graph with injected outliers"
DESCRIPTION = (
    "Reads GRAPH (g2o, TORO or iSAM; .gz too), adds wrong loop closures with the protocols of Sünderhauf & "
    "Protzel 2012 (dx, dy ~ N(0, 0.3 m), dθ ~ N(0, 10°), the information of the graph's real loop closures; "
    "edges with |i - j| = 1 are odometry), optimises with each method and prints ATE (after SE(2) "
    "alignment) against the ground truth — or against the outlier-free optimum without --ground-truth — "
    "with loop-closure precision/recall, iterations and seconds. With no outliers injected (--outliers 0, "
    "a graph with real wrong loop closures) it scores the methods on the graph as given, lists each "
    "method's accepted loop closures in the JSON, and leaves out precision/recall. The output says on how "
    "many vertices the ATE is scored (see --gt-stride for a truth of every K-th pose). Aliasing protocol: "
    "groups of wrong loop closures consistent with each other and the odometry (--outlier-mode aliasing). Methods: none (L2), huber, cauchy, tukey, "
    "geman_mcclure, welsch, dcs (constants in whitened units, optional NAME:CONSTANT), gnc-tls, gnc-gm, "
    "gnc-tls-auto / gnc-gm-auto (inlier threshold from the graph's own residuals), and "
    "screened[-KERNEL] (support pre-screen, robust stage, gated least squares) and verified (ours: the "
    "screened method on the folded odometry chains, confirmed by χ² gates from the stated noise model or "
    "competing with a Cauchy stage + gated least squares, the most self-consistent set kept).")


def add_arguments(parser) -> None:
    from ..study.compare import DEFAULT_METHODS
    from ..study.outliers import MODES

    parser.add_argument("graph", metavar="GRAPH", help="pose graph file")
    parser.add_argument("--ground-truth", metavar="GT", help="g2o/TORO graph (VERTEX lines), TUM file with "
                        "vertex ids as stamps, or 'x y theta' rows per vertex id")
    parser.add_argument("--gt-stride", type=int, default=1, metavar="K",
                        help="ground-truth vertex k is graph vertex OFFSET + K*k (e.g. 10 for a GPS truth of "
                             "every tenth pose); the ATE is scored on the vertices it covers")
    parser.add_argument("--gt-offset", type=int, default=0, metavar="OFFSET", help="see --gt-stride")
    amount = parser.add_mutually_exclusive_group()
    amount.add_argument("--outliers", type=int, metavar="N", help="number of wrong loop closures to inject (none "
                        "if no amount is given; 0 for graphs whose wrong loop closures are already in them)")
    amount.add_argument("--outlier-percent", type=float, metavar="P",
                        help="wrong loop closures as a percentage of the real ones")
    amount.add_argument("--mix", metavar="MODE:N,...", help="several protocols at once, e.g. "
                        "random:1000,local-group:200 (counts are edges; N%% for percentages)")
    parser.add_argument("--outlier-mode", choices=MODES, default="random",
                        help="Sünderhauf & Protzel protocol for the injected loop closures")
    parser.add_argument("--group-size", type=int, default=10, metavar="K", help="edges per outlier group")
    parser.add_argument("--window", type=int, default=50, help="max |i - j| of local outliers (poses); min "
                        "|a - b| of aliasing groups")
    parser.add_argument("--spacing", type=int, default=5, help="poses between the edges of an aliasing group")
    parser.add_argument("--kernels", default=",".join(DEFAULT_METHODS), help="comma-separated methods")
    parser.add_argument("--seed", type=int, default=0, help="seed of the outlier injection (same seed, same outliers)")
    parser.add_argument("--json", metavar="OUT.json", help="write the results as JSON")
    parser.add_argument("--plot", metavar="OUT.png", help="write a bar chart of ATE and time per method")


def specs_from_args(args):
    from ..errors import RsmError
    from ..study.outliers import OutlierSpec, parse_specs

    if args.group_size < 1 or args.window < 2 or args.spacing < 1:
        raise RsmError("--group-size and --spacing must be >= 1 and --window >= 2")
    try:
        if args.mix:
            return parse_specs(args.mix, group_size=args.group_size, window=args.window, spacing=args.spacing)
        if args.outlier_percent is not None:
            if args.outlier_percent < 0:
                raise RsmError("--outlier-percent must be >= 0")
            return [OutlierSpec(args.outlier_mode, percent=args.outlier_percent, group_size=args.group_size,
                                window=args.window, spacing=args.spacing)]
        n = 0 if args.outliers is None else args.outliers
        if n < 0:
            raise RsmError("--outliers must be >= 0")
        return [OutlierSpec(args.outlier_mode, count=n, group_size=args.group_size, window=args.window,
                            spacing=args.spacing)] if n else []
    except ValueError as exc:
        raise RsmError(str(exc)) from None


def main(args) -> int:
    import sys

    from ..atomic import write_json
    from ..errors import RsmError
    from ..io.g2o import read_graph
    from ..study.compare import compare, plot, table
    from ..study.ground_truth import read_ground_truth, remap_ids
    from ..study.solve import parse_method
    from ._logargs import refuse_clashing_outputs, refuse_overwriting_inputs

    refuse_clashing_outputs(json=args.json, plot=args.plot)
    for out in (args.json, args.plot):
        if out:
            refuse_overwriting_inputs(out, args.graph, args.ground_truth)
    try:
        methods = [parse_method(m) for m in args.kernels.split(",") if m.strip()]
    except ValueError as exc:
        raise RsmError(f"--kernels: {exc}") from None
    if not methods:
        raise RsmError("--kernels: no methods given")
    specs = specs_from_args(args)
    graph = read_graph(args.graph)
    truth = read_ground_truth(args.ground_truth) if args.ground_truth else None
    if truth is not None and (args.gt_stride != 1 or args.gt_offset != 0):
        truth = remap_ids(truth, args.gt_stride, args.gt_offset)
    elif (args.gt_stride != 1 or args.gt_offset != 0):
        raise RsmError("--gt-stride / --gt-offset need --ground-truth")
    if truth is not None:
        ids = graph.node_ids()
        covered = sum(i in truth for i in ids)
        if covered < 2:
            have = f"ids {min(truth)}–{max(truth)}" if truth else "no poses"
            raise RsmError(f"{args.ground_truth}: only {covered} of the {len(ids)} vertex ids of {args.graph} "
                           f"have a ground-truth pose here (this file has {have}); is it the right file?")
    try:
        report = compare(graph, methods, truth=truth, specs=specs, seed=args.seed,
                         on_result=lambda r: print(f"  done {r['kernel']}: ATE {r['ate_m']:.4f} m in "
                                                   f"{r['seconds']:.2f} s", file=sys.stderr, flush=True))
    except ValueError as exc:
        raise RsmError(f"{args.graph}: {exc}") from None
    report["graph"] = args.graph
    report["ground_truth"] = args.ground_truth or report["ground_truth"]
    print(table(report))
    if args.json:
        write_json(args.json, report)
    if args.plot:
        plot(report, args.plot)
    return 0

