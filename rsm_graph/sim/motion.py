"""Robot motion: a unicycle following waypoints, and wheel odometry with scale/heading drift and slips.

The ground truth is integrated at a fine internal step (``dt``) and sampled at the sensor stamps. The
odometry integrates the *measured* body-frame increments of every internal step, so its error grows with
distance travelled, as wheel odometry does:

* scale error: translation measured as ``(1 + scale_error)`` times the truth (wrong wheel radius);
* heading drift: ``heading_drift_deg_per_m`` of yaw per metre driven (unequal wheel radii) plus a yaw
  scale error on turns;
* white noise on every increment, growing with the square root of the distance/angle moved;
* slip events (Poisson, ``slip_per_min``): for ``slip_seconds`` the wheels over-count translation by a
  random factor and the heading picks up a random yaw rate, as on a slippery floor.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UsageError
from .. import se2


@dataclass(frozen=True)
class MotionConfig:
    speed: float = field(default=1.0, metadata=dict(min=0.05, max=5.0, help="cruise speed (m/s)"))
    turn_rate_deg: float = field(default=60.0, metadata=dict(min=1.0, max=720.0, help="maximum turn rate (deg/s)"))
    accel: float = field(default=0.6, metadata=dict(min=0.05, max=10.0, help="acceleration limit (m/s²)"))
    tolerance: float = field(default=0.25, metadata=dict(min=0.01, max=5.0,
                                                         help="distance at which a waypoint counts as reached (m)"))
    dt: float = field(default=0.01, metadata=dict(min=0.001, max=0.1, help="integration step (s)"))


@dataclass(frozen=True)
class OdometryConfig:
    scale_error: float = field(default=0.02, metadata=dict(min=-0.5, max=0.5,
                                                           help="fractional translation scale error"))
    heading_drift_deg_per_m: float = field(default=0.15, metadata=dict(min=-20.0, max=20.0,
                                                                      help="yaw drift per metre driven (deg/m)"))
    yaw_scale_error: float = field(default=0.01, metadata=dict(min=-0.5, max=0.5,
                                                               help="fractional error of measured turns"))
    trans_noise: float = field(default=0.01, metadata=dict(min=0.0, max=1.0,
                                                           help="translation noise (m per √m)"))
    rot_noise_deg: float = field(default=0.5, metadata=dict(min=0.0, max=20.0,
                                                            help="yaw noise (deg per √(m + rad))"))
    slip_per_min: float = field(default=1.5, metadata=dict(min=0.0, max=60.0, help="slip events per minute"))
    slip_seconds: float = field(default=1.0, metadata=dict(min=0.0, max=10.0, help="duration of a slip (s)"))
    slip_gain: float = field(default=0.5, metadata=dict(min=0.0, max=5.0,
                                                        help="largest translation over-count during a slip (fraction)"))
    slip_yaw_deg_s: float = field(default=8.0, metadata=dict(
        min=0.0, max=180.0, help="std of the yaw rate picked up during a slip (deg/s)"))


def follow_waypoints(waypoints: np.ndarray, cfg: MotionConfig, start_heading: float | None = None,
                     max_time: float | None = None) -> np.ndarray:
    """Ground-truth base poses (T, 3) at every internal step of a unicycle driving through ``waypoints``.

    The robot turns towards the next waypoint at most ``turn_rate_deg``, slows down while its heading
    error is large (turning on the spot at sharp corners) and accelerates within ``accel``. With
    ``max_time`` it stops after that many seconds even if the route goes on.
    """
    wps = np.asarray(waypoints, dtype=float)
    if len(wps) < 2:
        raise UsageError("a route needs at least 2 waypoints")
    heading = (np.arctan2(*(wps[1] - wps[0])[::-1]) if start_heading is None else start_heading)
    pose = np.array([wps[0, 0], wps[0, 1], heading])
    w_max = np.deg2rad(cfg.turn_rate_deg)
    legs = np.diff(wps, axis=0)
    leg_dir = np.arctan2(legs[:, 1], legs[:, 0])
    # turn at each waypoint between its incoming and outgoing legs (the last waypoint: a full stop)
    corner = np.concatenate([[0.0], np.abs(se2.wrap_angle(np.diff(leg_dir))), [np.pi]])
    v = 0.0
    out = [pose]
    target = 1
    # a generous bound on the steps, so a waypoint the robot cannot reach cannot hang the simulation
    max_steps = int(10 * (np.sum(np.hypot(*np.diff(wps, axis=0).T)) / cfg.speed + 10 * len(wps)) / cfg.dt)
    if max_time is not None:
        max_steps = min(max_steps, int(round(max_time / cfg.dt)))
    while len(out) <= max_steps:
        d = wps[target] - pose[:2]
        dist = np.hypot(*d)
        if dist < cfg.tolerance:
            target += 1
            if target == len(wps):
                break
            continue
        err = se2.wrap_angle(np.arctan2(d[1], d[0]) - pose[2])
        w = float(np.clip(3.0 * err, -w_max, w_max))
        v_goal = cfg.speed * max(0.0, np.cos(err)) ** 4
        if corner[target] > np.deg2rad(30.0):  # brake before a sharp corner so as not to overshoot it
            v_goal = min(v_goal, np.sqrt(2.0 * cfg.accel * max(dist - cfg.tolerance, 0.0)) + 0.05)
        v = float(np.clip(v_goal, v - cfg.accel * cfg.dt, v + cfg.accel * cfg.dt))
        pose = se2.compose(pose, se2.exp(np.array([v * cfg.dt, 0.0, w * cfg.dt])))
        out.append(pose)
    return np.array(out)


def sample(poses: np.ndarray, dt: float, stamps_rel: np.ndarray) -> np.ndarray:
    """Poses of a fixed-step sequence at relative times ``stamps_rel`` (nearest step, which is exact
    when the sensor period is a multiple of ``dt``)."""
    idx = np.clip(np.round(np.asarray(stamps_rel) / dt).astype(int), 0, len(poses) - 1)
    return poses[idx]


def slip_intervals(duration: float, cfg: OdometryConfig,
                   rng: np.random.Generator) -> list[tuple[float, float, float, float]]:
    """(start, end, translation gain, yaw rate rad/s) of every slip event within ``duration`` seconds."""
    events = []
    if cfg.slip_per_min <= 0 or cfg.slip_seconds <= 0:
        return events
    t = rng.exponential(60.0 / cfg.slip_per_min)
    while t < duration:
        gain = rng.uniform(0.3, 1.0) * cfg.slip_gain
        yaw_rate = rng.normal(0.0, np.deg2rad(cfg.slip_yaw_deg_s))
        events.append((float(t), float(t + cfg.slip_seconds), float(gain), float(yaw_rate)))
        t += cfg.slip_seconds + rng.exponential(60.0 / cfg.slip_per_min)
    return events


def wheel_odometry(truth: np.ndarray, dt: float, cfg: OdometryConfig, rng: np.random.Generator,
                   slips: list[tuple[float, float, float, float]] = ()) -> np.ndarray:
    """Odometry poses (T, 3), starting at the true first pose, from the true step poses ``truth``."""
    inc = se2.between(truth[:-1], truth[1:])              # true body-frame increments (T-1, 3)
    dist = np.hypot(inc[:, 0], inc[:, 1])
    n = len(inc)
    meas = inc.copy()
    meas[:, :2] *= 1.0 + cfg.scale_error
    meas[:, 2] = inc[:, 2] * (1.0 + cfg.yaw_scale_error) + np.deg2rad(cfg.heading_drift_deg_per_m) * dist
    meas[:, :2] += rng.normal(0.0, 1.0, (n, 2)) * cfg.trans_noise * np.sqrt(dist)[:, None]
    meas[:, 2] += rng.normal(0.0, 1.0, n) * np.deg2rad(cfg.rot_noise_deg) * np.sqrt(dist + np.abs(inc[:, 2]))
    t = np.arange(n) * dt
    for start, end, gain, yaw_rate in slips:
        during = (t >= start) & (t < end) & (dist > 0)
        meas[during, :2] *= 1.0 + gain
        meas[during, 2] += yaw_rate * dt
    # composing the increments on the right, vectorised: heading is a running sum, and each step's
    # translation is rotated by the heading before it
    theta = truth[0, 2] + np.concatenate([[0.0], np.cumsum(meas[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    step = np.column_stack([c * meas[:, 0] - s * meas[:, 1], s * meas[:, 0] + c * meas[:, 1]])
    xy = truth[0, :2] + np.vstack([[0.0, 0.0], np.cumsum(step, axis=0)])
    return np.column_stack([xy, se2.wrap_angle(theta)])
