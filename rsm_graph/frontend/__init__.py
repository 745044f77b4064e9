"""Robust SE(2) scan matching: correspondences, robust kernels, Gauss-Newton/IRLS, covariance,
degeneracy, temporal persistence."""
