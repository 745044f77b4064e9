"""SE(2) conventions, as small pure NumPy functions.

A pose is ``(x, y, theta)``; ``a_T_b`` maps points from frame b into frame a: ``q_a = R(theta) p_b + t``.
Composition is ``a_T_c = compose(a_T_b, b_T_c)``; the relative pose of b seen from a is
``between(w_T_a, w_T_b) = inverse(w_T_a) ∘ w_T_b`` (GTSAM's ``Pose2.between``, the measurement of a
``BetweenFactorPose2(a, b, ...)``). Tangent vectors and covariances use GTSAM's Pose2 order (x, y, θ),
with increments applied on the right: ``T ← T ∘ Exp(ξ)`` (GTSAM's ``retract``).

Every function accepts a single pose (3,) or a stack (N, 3) and angles are always wrapped to (-π, π].
"""
from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * np.pi


def wrap_angle(a):
    """Wrap angles to (-π, π]."""
    if isinstance(a, (float, np.floating)):   # one angle: Python's float % is NumPy's remainder, bit for bit
        w = (float(a) + math.pi) % _TWO_PI - math.pi
        return math.pi if w == -math.pi else w
    a = np.asarray(a, dtype=float)
    w = np.remainder(a + np.pi, _TWO_PI) - np.pi
    return np.where(w == -np.pi, np.pi, w) if w.ndim else (np.pi if w == -np.pi else float(w))


def rot(theta) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def compose(a, b) -> np.ndarray:
    """a ∘ b for poses (3,) or (N, 3) (broadcast)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape == b.shape == (3,):   # one pose each: the same arithmetic on scalars, without the stack
        c, s = np.cos(a[2]), np.sin(a[2])
        return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, th], axis=-1)


def inverse(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape == (3,):
        c, s = np.cos(a[2]), np.sin(a[2])
        return np.array([-(c * a[0] + s * a[1]), -(-s * a[0] + c * a[1]), wrap_angle(-a[2])])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def between(a, b) -> np.ndarray:
    """a⁻¹ ∘ b: pose b expressed in frame a."""
    return compose(inverse(a), b)


def adjoint(pose) -> np.ndarray:
    """SE(2) adjoint in GTSAM's (x, y, θ) order, (3, 3) for a pose (3,) or (N, 3, 3) for a stack:
    Exp(Ad(T) ξ) = T Exp(ξ) T⁻¹ (GTSAM's ``Pose2.AdjointMap``); it moves a tangent perturbation across frames."""
    t = np.asarray(pose, dtype=float)
    T = t.reshape(-1, 3)
    c, s, x, y = np.cos(T[:, 2]), np.sin(T[:, 2]), T[:, 0], T[:, 1]
    A = np.zeros((len(T), 3, 3))
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2] = c, -s, y
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 2] = s, c, -x
    A[:, 2, 2] = 1.0
    return A[0] if t.ndim == 1 else A


def transport(pose, cov) -> np.ndarray:
    """Ad(T) Σ Ad(T)ᵀ: a covariance (or a stack of them) moved across the frame change ``pose``."""
    A = adjoint(pose)
    return A @ cov @ np.swapaxes(A, -1, -2)


def transform_points(pose, points) -> np.ndarray:
    """Map (N, 2) points from the pose's child frame into its parent frame: R p + t. ``pose`` is one
    (3,) pose, or (N, 3) with one pose per point."""
    pose = np.asarray(pose, dtype=float)
    pts = np.asarray(points, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    out = np.empty_like(pts)
    out[:, 0] = c * pts[:, 0] - s * pts[:, 1] + pose[..., 0]
    out[:, 1] = s * pts[:, 0] + c * pts[:, 1] + pose[..., 1]
    return out


def exp(xi) -> np.ndarray:
    """SE(2) exponential of a tangent vector (vx, vy, ω), GTSAM's ``Pose2.Expmap``."""
    xi = np.asarray(xi, dtype=float)
    vx, vy, w = xi[..., 0], xi[..., 1], xi[..., 2]
    small = np.abs(w) < 1e-9
    w_safe = np.where(small, 1.0, w)
    s_over = np.where(small, 1.0 - w * w / 6.0, np.sin(w) / w_safe)
    c_over = np.where(small, w / 2.0, (1.0 - np.cos(w)) / w_safe)
    x = s_over * vx - c_over * vy
    y = c_over * vx + s_over * vy
    return np.stack([x, y, wrap_angle(w)], axis=-1)


def log(pose) -> np.ndarray:
    """Inverse of :func:`exp` (GTSAM's ``Pose2.Logmap``)."""
    p = np.asarray(pose, dtype=float)
    if p.shape == (3,):   # one pose: the same arithmetic on scalars
        x, y, w = p[0], p[1], wrap_angle(p[2])
        half = w / 2.0
        a = 1.0 - w * w / 12.0 if abs(w) < 1e-9 else half * np.cos(half) / np.sin(half)
        return np.array([a * x + half * y, -half * x + a * y, w])
    x, y, w = p[..., 0], p[..., 1], wrap_angle(p[..., 2])
    small = np.abs(w) < 1e-9
    w_safe = np.where(small, 1.0, w)
    half = w / 2.0
    # V^{-1} for SE(2): [[a, b], [-b, a]] with a = (w/2) cot(w/2), b = w/2
    a = np.where(small, 1.0 - w * w / 12.0, half * np.cos(half) / np.where(small, 1.0, np.sin(half)))
    del w_safe
    vx = a * x + half * y
    vy = -half * x + a * y
    return np.stack([vx, vy, w], axis=-1)


def canonical(p) -> np.ndarray:
    """One pose (x, y, θ) with θ wrapped into (-π, π] as atan2(sin θ, cos θ): the form every pose takes
    where it enters the library (a scan's odometry, a match), bit for bit the angle ``gtsam.Pose2``
    returns after storing θ as its rotation's (cos θ, sin θ)."""
    x, y, th = (float(v) for v in np.asarray(p, dtype=float).reshape(3))
    return np.array([x, y, math.atan2(math.sin(th), math.cos(th))])


def to_pose2(p):
    """(x, y, θ) or an existing Pose2 → ``gtsam.Pose2``."""
    import gtsam

    if isinstance(p, gtsam.Pose2):
        return p
    p = np.asarray(p, dtype=float).reshape(3)
    return gtsam.Pose2(float(p[0]), float(p[1]), float(p[2]))


def from_pose2(p) -> np.ndarray:
    """``gtsam.Pose2`` (or anything of length 3) → np.array([x, y, θ])."""
    if hasattr(p, "theta"):
        return np.array([p.x(), p.y(), p.theta()])
    return np.asarray(p, dtype=float).reshape(3)


def interpolate(a, b, alpha: float) -> np.ndarray:
    """Pose at fraction ``alpha`` of the way from a to b (along the geodesic a ∘ Exp(α Log(a⁻¹ b)))."""
    return compose(a, exp(alpha * log(between(a, b))))


# Single-pose fast paths in plain floats. The NumPy functions above handle stacks but cost ~100 µs per
# call on one 3-vector; the matcher's Gauss-Newton loop and the odometry interpolation of every scan call
# these thousands of times. Tests check they agree with the vectorised versions.

def retract_one(pose, xi) -> np.ndarray:
    """pose ∘ Exp(ξ) for one pose."""
    w = float(xi[2])
    if abs(w) < 1e-9:
        a, b = 1.0 - w * w / 6.0, w / 2.0
    else:
        a, b = math.sin(w) / w, (1.0 - math.cos(w)) / w
    dx, dy = a * xi[0] - b * xi[1], b * xi[0] + a * xi[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    th = math.remainder(pose[2] + w, 2.0 * math.pi)
    return np.array([pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy, th])


def log_between_one(a, b) -> tuple[float, float, float]:
    """Log(a⁻¹ ∘ b) for one pair of poses."""
    ath = float(a[2])
    c, s = math.cos(ath), math.sin(ath)
    dx, dy = float(b[0]) - float(a[0]), float(b[1]) - float(a[1])
    x, y = c * dx + s * dy, -s * dx + c * dy
    w = math.remainder(float(b[2]) - ath, 2.0 * math.pi)
    # V(w)⁻¹ (x, y) with V⁻¹ = [[h cot h, h], [−h, h cot h]], h = w / 2
    h = 0.5 * w
    k = 1.0 - w * w / 12.0 if abs(w) < 1e-9 else h * math.cos(h) / math.sin(h)
    return k * x + h * y, -h * x + k * y, w


def interpolate_one(a, b, alpha: float) -> np.ndarray:
    """:func:`interpolate` for one pair of poses."""
    vx, vy, w = log_between_one(a, b)
    return retract_one(np.asarray(a, dtype=float), (alpha * vx, alpha * vy, alpha * w))
