"""Tracking: scans in; keyframes, their front-end poses and the sequential edges of the pose graph out.

* ``preprocess`` — range limits, de-skewing and voxel downsampling of a scan's points
* ``keyframes`` — when a scan becomes a keyframe (distance, angle, time)
* ``submap`` — the local map: several keyframes' points merged in one keyframe's frame
* ``motion`` — the motion prior: initial guesses, the odometry's prediction, the laser's velocity,
  match/odometry fusion
* ``decision`` — which candidate alignment to take, by the scans' evidence and the motion prior
* ``tracker`` — :class:`~rsm_graph.tracking.tracker.Tracker`, matching every scan against the local map
* ``trajectory`` — where every scan hangs on the keyframe chain, and its pose after optimisation
"""
