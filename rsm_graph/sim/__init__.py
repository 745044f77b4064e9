"""Simulation: worlds, a ray-cast 2D LiDAR, robot motion with odometry drift, moving bodies, logs."""
