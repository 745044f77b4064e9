"""Graph-level robust-kernel study: outlier injection, kernel comparison, Dask sweeps."""
