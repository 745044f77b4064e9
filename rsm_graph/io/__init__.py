"""Readers (CARMEN, ROS bags → Scan) and writers (TUM, KITTI, g2o, CSV, occupancy maps)."""
