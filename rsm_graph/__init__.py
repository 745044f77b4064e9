"""rsm_graph: robust 2D LiDAR scan matching and GTSAM pose-graph SLAM.

Data flow:  log → scans (io) → tracking (frontend matcher against the local map; keyframes, sequential
edges) → graph (backend: loop closer, GTSAM optimisation) → trajectory (tracking.trajectory: a pose for
every scan) → outputs (io writers: TUM/KITTI/g2o/maps, report.json). pipeline.py runs it; config.py holds
the whole config schema; result.py the typed run result and report. Poses are NumPy (x, y, θ) arrays
everywhere; GTSAM appears only in backend/ and study/.
"""
from __future__ import annotations

__version__ = "0.1.0"

# Lazy exports keep `import rsm_graph` (and the CLI's --help) fast: GTSAM and SciPy load on first use.
_EXPORTS = {
    "match_scans": "rsm_graph.frontend.matcher",
    "MatchConfig": "rsm_graph.frontend.config",
    "MatchResult": "rsm_graph.frontend.result",
    "PersistenceFilter": "rsm_graph.frontend.persistence",
    "read_scans": "rsm_graph.io.scans",
    "Scan": "rsm_graph.io.scan",
    "RsmError": "rsm_graph.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'rsm_graph' has no attribute {name!r}")
