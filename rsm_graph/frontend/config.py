"""Configuration of the scan matcher and of the temporal persistence filter (frozen, validated once).

Build from YAML/dicts with ``rsm_graph.config.from_dict(MatchConfig, mapping)``; the defaults are the
choices measured best by ``benchmarks/frontend.py`` (see its per-kernel table).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Kernel = Literal["l2", "huber", "tukey", "cauchy", "geman_mcclure", "em"]


@dataclass(frozen=True)
class PersistenceConfig:
    window: int = field(default=5, metadata=dict(min=1, max=50, help="number L of previous scans compared"))
    radius: float = field(default=0.15, metadata=dict(
        min=0.001, help="metres: a point counts as re-observed if a previous return lies this close"))
    p_static: float = field(default=0.85, metadata=dict(
        min=0.01, max=0.99, help="p_s: probability that a static point is re-observed in a previous scan"))
    p_dynamic: float = field(default=0.2, metadata=dict(
        min=0.01, max=0.99, help="p_d: probability that a moving point is re-observed in a previous scan"))
    tau: float = field(default=0.0, metadata=dict(
        help="log-likelihood-ratio threshold: a point with LLR(static:dynamic) below tau is dynamic"))
    beam_tolerance: float = field(default=0.02, metadata=dict(
        min=0.0, help="radians: a previous beam this close in bearing can testify about a point"))

    def __post_init__(self):
        if self.p_dynamic >= self.p_static:
            raise ValueError("p_dynamic must be smaller than p_static")


@dataclass(frozen=True)
class MatchConfig:
    kernel: Kernel = field(default="cauchy", metadata=dict(
        help="robust kernel for IRLS weights w = psi(s)/s; 'em' = Gaussian+uniform mixture responsibilities"))
    final_kernel: Literal["none", "tukey", "cauchy", "geman_mcclure"] = field(
        default="geman_mcclure", metadata=dict(
            help="graduated robustness: from the selected solution, continue at the final gate with this "
                 "redescending kernel (its own 95%-efficiency constant), kept only if final_accept_z says it fits "
                 "clearly tighter; 'kernel' finds the basin, the final kernel stops the movers' pull. none = one "
                 "stage (also ignored for em). Run on every match it would also re-weight good fits, hence "
                 "final_max_inlier_ratio"))
    final_accept_z: float = field(default=2.0, metadata=dict(
        help="the final stage's pose replaces the first stage's only if its median |residual| (matched points, "
             "final gate) is lower by more than this many standard errors of a difference of two medians of "
             "n half-normal residuals (a drop beyond 1.65 z / sqrt(n)): a clearly tighter fit, not a "
             "re-weighting of a good one, and by more than min_sigma in metres. Negative: always keep it"))
    final_max_inlier_ratio: float = field(default=0.75, metadata=dict(
        min=0.0, max=1.0, help="the final stage runs only on matches whose first-stage inlier ratio is below this: "
                               "where a large share of the points is unexplained, movers may pull the fit; where "
                               "nearly all are explained it can only re-weight a good fit (1: every match)"))
    metric: Literal["point_to_point", "point_to_line"] = field(default="point_to_line", metadata=dict(
        help="residual: point-to-line uses target normals (falls back to point-to-point where none fit)"))
    scale: Literal["mad", "fixed"] = field(default="mad", metadata=dict(
        help="residual scale sigma: re-estimated by MAD every iteration, or the fixed 'sigma'"))
    k: float | None = field(default=None, metadata=dict(
        min=0.01, help="kernel constant in units of sigma (delta = k*sigma); null = the kernel's 95%-efficiency value"))
    sigma: float = field(default=0.02, metadata=dict(
        min=1e-6, help="metres: the residual scale when scale = fixed (EM always estimates its own)"))
    min_sigma: float = field(default=0.002, metadata=dict(
        min=1e-9, help="metres: floor of the MAD scale (noise-free data would otherwise give sigma = 0)"))
    source_spacing: float = field(default=0.1, metadata=dict(
        min=0.0, help="metres: iterate on source points thinned to this spacing along the scan (0 = all); "
                      "the final weights and covariance use every point"))
    keep_ratio: float = field(default=1.0, metadata=dict(
        min=0.1, max=1.0, help="trimming: fraction of the closest correspondences kept each iteration"))
    max_correspondence_distance: float = field(default=1.0, metadata=dict(
        min=0.001, help="metres: initial gate on correspondence distance (annealed down)"))
    min_correspondence_distance: float = field(default=0.2, metadata=dict(
        min=0.001, help="metres: final gate after annealing"))
    anneal: float = field(default=0.7, metadata=dict(
        min=0.05, max=1.0, help="gate multiplier per iteration until the final gate is reached"))
    gate_sigmas: float = field(default=10.0, metadata=dict(
        min=1.0, help="the gate also shrinks to this many robust sigmas once the fit is good"))
    reuse_distance: float = field(default=0.005, metadata=dict(
        min=0.0, help="metres: correspondences are kept when no source point moved farther in a step"))
    max_iterations: int = field(default=40, metadata=dict(min=1, max=1000, help="Gauss-Newton iteration limit"))
    tolerance_translation: float = field(default=1e-3, metadata=dict(
        min=0.0, help="metres: converged when the increment is below this and the rotation tolerance "
                      "(the final step on all points moves the thinned solution by 1-3 mm anyway)"))
    tolerance_rotation: float = field(default=1e-3, metadata=dict(min=0.0, help="radians (see above)"))
    tolerance_cost: float = field(default=1e-4, metadata=dict(
        min=0.0, help="converged when the relative cost drop is below this and the inlier ratio is stable"))
    normal_neighbors: int = field(default=7, metadata=dict(
        min=3, max=50, help="target neighbours used to fit a line normal"))
    normal_radius: float = field(default=2.0, metadata=dict(
        min=0.001, help="metres: neighbours farther than this do not take part in the normal fit"))
    normal_max_curvature: float = field(default=0.3, metadata=dict(
        min=0.0, max=0.5, help="lambda_min/(lambda_min+lambda_max) above which a neighbourhood is not a line"))
    inlier_sigmas: float = field(default=3.0, metadata=dict(
        min=0.1, help="a point is an inlier if its final residual is below this many sigmas"))
    inlier_distance: float = field(default=0.1, metadata=dict(
        min=0.0, help="metres: cap on the inlier threshold, so a wrong alignment cannot buy inliers with a large sigma"))
    initial_search: Literal["auto", "always", "never"] = field(default="auto", metadata=dict(
        help="correlative global search: 'auto' runs it only when the local solution looks bad"))
    search_window_xy: float = field(default=1.2, metadata=dict(
        min=0.0, help="metres: half-width of the correlative search window"))
    search_window_theta: float = field(default=0.6, metadata=dict(
        min=0.0, max=3.1416, help="radians: half-width of the correlative search window in heading"))
    search_thinned: bool = field(default=True, metadata=dict(
        help="the correlative search also scores the source thinned to source_spacing, where every point stands "
             "for the same length of surface (a nearby body hit by many beams cannot outvote the walls, as in the "
             "choice among the refined candidates), and the winners of both searches are refined"))
    search_resolution: float = field(default=0.05, metadata=dict(
        min=0.005, help="metres: cell size of the correlative search's finest grid"))
    search_method: Literal["coarse_to_fine", "branch_bound"] = field(default="coarse_to_fine", metadata=dict(
        help="correlative search: coarse_to_fine = every pose of a grid 4 times coarser, then the best few "
             "rescanned at the finest resolution; branch_bound = the best pose of the finest grid itself, found by "
             "branch and bound over a max-pyramid of the target's field (built once per target)"))
    auto_min_inlier_ratio: float = field(default=0.5, metadata=dict(
        min=0.0, max=1.0, help="'auto' search runs when the local match's inlier ratio is below this"))
    auto_max_correction: tuple[float, float] = field(default=(0.3, 0.1), metadata=dict(
        help="metres, radians: 'auto' search also runs when the local match moved the guess farther than this"))
    degeneracy_condition: float = field(default=25.0, metadata=dict(
        min=1.0, help="condition number of the (scale-balanced) J^T W J above which a match is degenerate"))
    covariance: Literal["raw", "calibrated"] = field(default="calibrated", metadata=dict(
        help="raw = sigma^2 (J^T W J)^-1; calibrated = M-estimator sandwich (bread from psi', meat over blocks of "
             "consecutive beams), robust to correlated beams"))
    covariance_block: int = field(default=8, metadata=dict(
        min=1, help="source points per block, consecutive in bearing order, in the calibrated (cluster-robust) covariance"))
    persistence: PersistenceConfig = field(default_factory=PersistenceConfig, metadata=dict(
        help="temporal persistence filter (dynamic-point detection over the last scans)"))

    def __post_init__(self):
        if self.min_correspondence_distance > self.max_correspondence_distance:
            raise ValueError("min_correspondence_distance must not exceed max_correspondence_distance")
        if len(self.auto_max_correction) != 2 or min(self.auto_max_correction) < 0:
            raise ValueError("auto_max_correction must be two non-negative numbers (metres, radians)")
