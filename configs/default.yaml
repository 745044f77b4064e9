# rsm-graph default pipeline configuration (the same values as the built-in defaults).
# Every key is optional: a config file only needs the keys it changes. Full reference: docs/config.md.
# Per-log files (configs/LOG.yaml, read by benchmarks/radish.py) may state sensor facts only: the three
# radish bags' files state the sweep time their bags do not record (FR079's laser offset comes from /tf_static).
sensor:
  scan_topic: null        # bag topic / CARMEN laser message (null: automatic)
  odom_topic: null
  beam_spacing_deg: null  # null: as stored in the log
  range_max: null         # null: as stored in the log
  laser_offset: null      # [x m, y m, theta deg] base_T_laser; null: from the log (/tf_static)
  scan_duration: null     # seconds from first to last beam (de-skewing); null: as recorded (ROS time_increment), else 0
preprocess:
  min_range: 0.0
  max_range: null
  voxel: 0.05
  min_points: 20
keyframes:
  distance: 0.3
  angle: 10.0
  time: 10.0
submap:
  keyframes: 5
  keyframes_without_loops: 50
  voxel: 0.05
nonkeyframes: match
matcher: {}               # the front end's own defaults (rsm_graph.frontend.config.MatchConfig)
dynamics:
  labels: false
  window: 10
  stride: 5
  prior_weights: false
  static_map: true
  clear_views: 2
  clear_sigmas: 3.0
  clear_earlier: false
odometry:
  sigma_xy: 0.02
  sigma_xy_per_m: 0.1
  sigma_theta: 0.5
  sigma_theta_per_rad: 0.1
  sigma_theta_per_m: 2.0
  missing_sigma: 10.0
edge_policy:
  enabled: true
  min_inlier_ratio: 0.5
  low_inlier_action: drop
  inflate_factor: 100.0
  degenerate_sigma: 1.0
motion_prior:
  enabled: true
  gate_probability: 0.999
  override_inlier_ratio: 0.6
  span_gate: false
  seconded: false
  ambiguity_margin: 0.05
loop_closure:
  enabled: true
  search_radius: 4.0
  min_travel: 10.0
  every: 3
  max_candidates: 2
  retry_after: 3.0
  conflict_path: 5.0
  submap_keyframes: 5
  min_inlier_ratio: 0.6
  gate_probability: 0.999
  drift_per_m: 0.05
  drift_deg_per_m: 0.5
  search_window_xy: 1.5
  max_search_radius: 10.0
  max_search_window_xy: 4.0
  search_resolution: 0.05
  search_window_theta: 20.0
  optimize_every: 50
  reoptimize_xy: 0.2
  reoptimize_deg: 2.0
backend:
  optimizer: lm
  kernel: geman_mcclure
  kernel_constant: null
  robust_edges: [match, odometry, loop]
  graduated: true
  max_iterations: 100
  relative_error_tol: 1.0e-06
  absolute_error_tol: 0.01
  fallback_to_initial: true
output:
  map_resolution: 0.05
  map: true
  png: true
