"""Robust SE(2) scan matching: correspondences, robust kernels, Gauss-Newton/IRLS, covariance,
degeneracy, temporal persistence.

Public entry points (import from the modules; this package file stays import-light):

* ``matcher.match_scans(source, target, initial_guess=None, config=None, prior_weights=None, *,
  initial_search=None) -> MatchResult`` — ``target`` may be an (M, 2) array or a prepared ``Target``.
* ``correspondences.prepare_target(points, config=None) -> Target`` — k-d tree + line normals built
  once; reuse it for many sources (submaps, loop-closure candidates).
* ``correlative.correlative_search(source, target, center, window_xy, window_theta, resolution)
  -> SearchResult`` (pose, score, coarse_score, runner_up) — global alignment in a window, e.g. to verify
  loop closures before refining them with ``match_scans(..., initial_guess=result.pose)``.
* ``persistence.PersistenceFilter(config).update(points, pose) -> PersistenceResult`` — ``weights`` feed
  ``prior_weights``; ``dynamic`` marks moving points.
* ``config.MatchConfig`` / ``config.PersistenceConfig`` — frozen, validated by ``rsm_graph.config``.
"""
