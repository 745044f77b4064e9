"""Simulated wheel odometry for a logged reference trajectory: a seeded, documented drift model.

The SLAM-corrected CARMEN logs carry scans and corrected poses but no trustworthy raw odometry (their
FLASER pose fields *are* the corrected poses). To run the pipeline on them as on a real robot, the
reference increments are corrupted here and integrated into an odometry trajectory; the reference
itself never reaches the pipeline.

Per increment δ = ref(k)⁻¹ ref(k+1) with path length d and turn dθ, the odometry increment is

    dx', dy' = (1 + s) · (dx, dy) + N(0, σ_xy² d)                        (scale error, random walk)
    dθ'      = (1 + r) dθ + b d + N(0, σ_θd² d + (σ_θr dθ)²)              (bias per metre and per radian)

with s, r, b drawn once per log (s ~ N(0, scale_sigma), r ~ N(0, turn_bias_sigma), b ~ N(0,
heading_bias_sigma)), plus rare events drawn per metre of path: *slips* (the wheels report
``slip_fraction`` more or less translation over one increment and a heading error of up to
``slip_heading_deg``), *jumps* (the odometry pose jumps by a large heading ``jump_heading_deg`` or
translation ``jump_xy`` in one increment and continues from there, as mit-csail's odometry does by 70° at
337.8 s) and *dropouts* (the odometry freezes for 1-``dropout_max_scans`` scans and then catches up
in one increment, as ACES' does for 7 % of its scans).

Default magnitudes come from the raw Freiburg bags' ``/odom`` against their ground-truth relations
(robust statistics, ACES / FR079 / MIT, as ``odometry_error_stats`` computes them and
``benchmarks/generalization.py`` prints them): on straight relations of 0.3-1 m the distance ratio's
median is 0.966 / 0.997 / 1.000 (scale_sigma 0.02), the signed heading error per metre's median 0.37 /
-1.21 / -0.21 °/m (heading_bias_sigma 1 °/m) with a MAD-σ of 0.8 / 1.5 / 1.9° at 0.34-0.49 m (about
1.5 °/√m), lateral error 0.014 / 0.084 / 0.022 m/√m (xy_walk 0.03); on turns the heading error per radian
turned has median 0.075 / -0.005 / -0.108 (turn_bias_sigma 0.08) and MAD-σ 0.20 / 0.34 / 0.20
(heading_walk_per_rad 0.2). Gross errors: 0 / 15 / 45 of the relations under 5 s have a heading error
> 10° or a translation error > 1 m (mit-csail's odometry jumps by tens of degrees), and 497 of 7373 ACES
scan intervals have frozen odometry; the rates of jumps, slips and dropouts per 100 m below put a few
of each into every log.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import se2


@dataclass(frozen=True)
class DriftModel:
    scale_sigma: float = field(default=0.02, metadata=dict(help="std of the per-log distance scale error"))
    turn_bias_sigma: float = field(default=0.08, metadata=dict(help="std of the per-log turn scale error"))
    heading_bias_sigma: float = field(default=np.radians(1.0), metadata=dict(
        help="std of the per-log heading bias, rad per metre driven"))
    xy_walk: float = field(default=0.03, metadata=dict(help="translation random walk, m per √m"))
    heading_walk_per_m: float = field(default=np.radians(1.5), metadata=dict(help="rad per √m driven"))
    heading_walk_per_rad: float = field(default=0.2, metadata=dict(help="heading std per radian turned"))
    slips_per_100m: float = field(default=1.0, metadata=dict(help="rate of wheel slips"))
    slip_fraction: float = field(default=0.5, metadata=dict(help="largest relative error of a slip's translation"))
    slip_heading_deg: float = field(default=5.0, metadata=dict(help="largest heading error of a slip"))
    jumps_per_100m: float = field(default=0.3, metadata=dict(help="rate of odometry jumps"))
    jump_heading_deg: tuple[float, float] = field(default=(20.0, 90.0), metadata=dict(help="heading jump range"))
    jump_xy: tuple[float, float] = field(default=(0.5, 2.0), metadata=dict(help="translation jump range (m)"))
    dropouts_per_100m: float = field(default=1.0, metadata=dict(help="rate of frozen-odometry episodes"))
    dropout_max_scans: int = field(default=3, metadata=dict(help="longest freeze, in scans"))


@dataclass(frozen=True, eq=False)
class DriftedOdometry:
    poses: np.ndarray   # (N, 3) simulated odometry (same frame convention as the reference)
    scale: float        # the log's draws
    turn_bias: float
    heading_bias: float  # rad per m
    events: tuple       # (scan index, kind, size) of each slip / jump / dropout


def drift_odometry(reference, model: DriftModel = DriftModel(), seed: int = 0) -> DriftedOdometry:
    """Corrupt the increments of ``reference`` (N, 3) with ``model`` and integrate them from its first pose."""
    ref = np.asarray(reference, dtype=float).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    s = rng.normal(0, model.scale_sigma)
    r = rng.normal(0, model.turn_bias_sigma)
    b = rng.normal(0, model.heading_bias_sigma)
    inc = se2.between(ref[:-1], ref[1:]) if len(ref) > 1 else np.zeros((0, 3))
    out = np.empty_like(inc)
    events = []
    frozen = 0           # scans still to freeze
    owed = np.zeros(3)   # motion swallowed by a freeze, paid out when it ends
    for k, (dx, dy, dth) in enumerate(inc):
        d = float(np.hypot(dx, dy))
        a = float(abs(se2.wrap_angle(dth)))
        xy = (1 + s) * np.array([dx, dy]) + rng.normal(0, model.xy_walk * np.sqrt(d), 2)
        th = (1 + r) * dth + b * d + rng.normal(0, np.sqrt(model.heading_walk_per_m ** 2 * d
                                                          + (model.heading_walk_per_rad * a) ** 2))
        if rng.random() < model.slips_per_100m * d / 100:
            f = rng.uniform(-model.slip_fraction, model.slip_fraction)
            xy = xy * (1 + f)
            th += np.radians(rng.uniform(-model.slip_heading_deg, model.slip_heading_deg))
            events.append((k + 1, "slip", float(f)))
        if rng.random() < model.jumps_per_100m * d / 100:
            if rng.random() < 0.5:
                j = np.radians(rng.uniform(*model.jump_heading_deg)) * rng.choice([-1, 1])
                th += j
                events.append((k + 1, "heading jump", float(np.degrees(j))))
            else:
                ang = rng.uniform(-np.pi, np.pi)
                m = rng.uniform(*model.jump_xy)
                xy = xy + m * np.array([np.cos(ang), np.sin(ang)])
                events.append((k + 1, "translation jump", float(m)))
        step = np.array([xy[0], xy[1], th])
        if frozen == 0 and rng.random() < model.dropouts_per_100m * d / 100:
            frozen = int(rng.integers(1, model.dropout_max_scans + 1))
            events.append((k + 1, "dropout", frozen))
        if frozen > 0:
            owed = se2.compose(owed, step)
            out[k] = 0.0
            frozen -= 1
            continue
        out[k] = se2.compose(owed, step)
        owed = np.zeros(3)
    poses = np.empty_like(ref)
    if len(ref):
        poses[0] = ref[0]
        for k in range(len(inc)):
            poses[k + 1] = se2.compose(poses[k], out[k])
    return DriftedOdometry(poses, float(s), float(r), float(b), tuple(events))


@dataclass(frozen=True)
class OdometryErrorStats:
    """Robust statistics of an odometry trajectory against reference relations (t1, t2, δ*)."""
    relations: int
    distance_ratio_median: float        # |odometry translation| / |reference translation| (d > 0.3 m)
    heading_err_deg_per_m_median: float  # |heading error| / d (d > 0.3 m)
    heading_err_per_rad_median: float    # |heading error| / |turn| (turn > 0.3 rad)
    trans_err_per_m_median: float
    heading_bias_deg_per_m: float        # median signed heading error / d on straight relations of 0.3-1 m
    heading_sigma_deg: float             # its MAD-σ (of the heading error itself) on those relations
    turn_bias: float                     # median signed heading error / turn (turn > 0.3 rad)
    turn_sigma: float                    # its MAD-σ
    jumps: int                           # relations under 5 s with > 10° or > 1 m of error
    short_relations: int
    frozen_fraction: float               # scan increments with no odometry motion at all


def odometry_error_stats(stamps, odom, relations, tol: float = 1e-3) -> OdometryErrorStats:
    """What :class:`DriftModel`'s defaults were read from: raw odometry (N, 3) at ``stamps`` against
    ``relations`` (an :class:`rsm_graph.io.relations.Relations`)."""
    from ..metrics import nearest_index

    stamps = np.asarray(stamps, dtype=float)
    odom = np.asarray(odom, dtype=float)
    i1 = nearest_index(stamps, relations.t1, tol)
    i2 = nearest_index(stamps, relations.t2, tol)
    ok = (i1 >= 0) & (i2 >= 0)
    ref = relations.rel[ok]
    est = se2.between(odom[i1[ok]], odom[i2[ok]])
    err = se2.between(ref, est)
    d = np.hypot(ref[:, 0], ref[:, 1])
    turn = np.abs(se2.wrap_angle(ref[:, 2]))
    signed = se2.wrap_angle(err[:, 2])
    eth = np.abs(signed)
    et = np.hypot(err[:, 0], err[:, 1])
    m, t = d > 0.3, turn > 0.3
    dt = (relations.t2 - relations.t1)[ok]
    short = dt <= 5.0
    inc = se2.between(odom[:-1], odom[1:]) if len(odom) > 1 else np.zeros((0, 3))

    def med(x):
        return float(np.median(x)) if len(x) else float("nan")

    def mad_sigma(x):
        return 1.4826 * med(np.abs(x - med(x))) if len(x) else float("nan")

    straight = (d > 0.3) & (d <= 1.0) & (turn < 0.2)
    per_turn = signed[t] / ref[t, 2]

    return OdometryErrorStats(
        relations=int(ok.sum()), distance_ratio_median=med(np.hypot(est[m, 0], est[m, 1]) / d[m]),
        heading_err_deg_per_m_median=med(np.degrees(eth[m]) / d[m]),
        heading_err_per_rad_median=med(eth[t] / turn[t]), trans_err_per_m_median=med(et[m] / d[m]),
        heading_bias_deg_per_m=med(np.degrees(signed[straight]) / d[straight]),
        heading_sigma_deg=mad_sigma(np.degrees(signed[straight])), turn_bias=med(per_turn),
        turn_sigma=mad_sigma(per_turn),
        jumps=int(((np.degrees(eth) > 10) | (et > 1.0))[short].sum()), short_relations=int(short.sum()),
        frozen_fraction=float(np.mean(np.all(inc == 0, axis=1))) if len(inc) else 0.0)
