"""`rsm-graph eval`: score a trajectory with the Freiburg relation metric, or ATE/RPE against a reference."""
from __future__ import annotations

HELP = "score a TUM trajectory: Freiburg relation metric (--relations) or ATE/RPE (--reference)"
DESCRIPTION = (
    "With --relations: the metric of Kümmerle et al. 2009 — for every relation (t1, t2, δ*), error = "
    "δ*⁻¹ ∘ (pose(t1)⁻¹ ∘ pose(t2)); mean ± std of |translation| (m) and |rotation| (deg) and of their "
    "squares. Relations whose stamps have no trajectory pose within --tol are counted and reported. "
    "With --reference: ATE after the least-squares SE(2) alignment, and RPE over --delta poses, on the poses "
    "whose stamps match within --tol.")


def add_arguments(parser) -> None:
    parser.add_argument("trajectory", metavar="TRAJ.tum", help="estimated trajectory (TUM format)")
    parser.add_argument("--relations", metavar="FILE", help="ground-truth relations (t1 t2 x y z roll pitch yaw)")
    parser.add_argument("--reference", metavar="REF.tum", help="reference trajectory for ATE and RPE")
    parser.add_argument("--tol", type=float, default=1e-3, help="stamp matching tolerance (s)")
    parser.add_argument("--delta", type=int, default=1, help="RPE pose offset (poses, >= 1)")
    parser.add_argument("--no-align", action="store_true", help="ATE without the SE(2) alignment")
    parser.add_argument("--json", metavar="OUT.json", help="also write the numbers as JSON")


def _relation_lines(r, tol: float) -> list[str]:
    return [
        f"relations: {r.n_used} used, {r.n_missing} missing (no trajectory stamp within {tol:g} s)",
        f"translation  {r.trans_mean:.4f} ± {r.trans_std:.4f} m      squared {r.trans2_mean:.4f} ± "
        f"{r.trans2_std:.4f} m²",
        f"rotation     {r.rot_mean_deg:.4f} ± {r.rot_std_deg:.4f} deg    squared {r.rot2_mean:.4f} ± "
        f"{r.rot2_std:.4f} deg²",
    ]


def main(args) -> int:
    import dataclasses
    import math

    from ..atomic import write_json
    from ..errors import RsmError
    from ..io.tum import read_tum
    from ..metrics import associate, ate, relation_error, rpe
    from ._logargs import refuse_overwriting_inputs

    if args.delta < 1:
        raise RsmError(f"--delta must be at least 1, got {args.delta}")
    if args.json:
        refuse_overwriting_inputs(args.json, args.trajectory, args.relations, args.reference)
    if not args.relations and not args.reference:
        raise RsmError("give --relations FILE and/or --reference REF.tum")
    if not (args.tol >= 0 and math.isfinite(args.tol)):
        raise RsmError(f"--tol must be a finite number >= 0, got {args.tol}")
    stamps, poses = read_tum(args.trajectory)
    out: dict = {"trajectory": args.trajectory, "poses": int(len(stamps))}
    lines = []
    if args.relations:
        from ..io.relations import read_relations

        rel = read_relations(args.relations)
        r = relation_error(stamps, poses, rel, tol=args.tol)
        if r.n_used == 0:
            raise RsmError(f"{args.relations}: none of the {len(rel)} relations has both stamps in "
                           f"{args.trajectory} (within {args.tol:g} s)")
        lines += _relation_lines(r, args.tol)
        out["relations"] = dataclasses.asdict(r)
    if args.reference:
        ref_t, ref_p = read_tum(args.reference)
        ia, ib = associate(stamps, ref_t, tol=args.tol)
        if len(ia) < 2:
            raise RsmError(f"{args.reference}: only {len(ia)} of {len(stamps)} trajectory stamps have a reference "
                           f"pose within {args.tol:g} s; need at least 2")
        a = ate(poses[ia], ref_p[ib], align=not args.no_align)
        if len(ia) <= args.delta:
            raise RsmError(f"--delta {args.delta} needs more than {args.delta} matched poses, got {len(ia)}")
        e = rpe(poses[ia], ref_p[ib], delta=args.delta)
        lines += [
            f"matched poses: {a.n} of {len(stamps)} (reference has {len(ref_t)})",
            f"ATE{'' if args.no_align else ' (SE(2)-aligned)'}  rmse {a.rmse:.4f} m  mean {a.mean:.4f}  "
            f"median {a.median:.4f}  max {a.max:.4f}  heading rmse {a.rot_rmse_deg:.3f} deg",
            f"RPE (delta {e.delta})  rmse {e.trans_rmse:.4f} m  mean {e.trans_mean:.4f}  median "
            f"{e.trans_median:.4f}  max {e.trans_max:.4f}  rotation rmse {e.rot_rmse_deg:.3f} deg",
        ]
        ate_d = dataclasses.asdict(a)
        ate_d["alignment"] = [float(v) for v in a.alignment]
        out["ate"] = ate_d
        out["rpe"] = dataclasses.asdict(e)
    print("\n".join(lines))
    if args.json:
        write_json(args.json, out)
    return 0
