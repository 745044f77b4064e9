"""rsm_graph: robust 2D LiDAR scan matching and GTSAM pose-graph SLAM.

Data flow (one subpackage per stage):  io (logs → Scan) → frontend (Scan pairs → MatchResult) →
backend (matches → GTSAM graph → poses) → pipeline (the whole run) → io writers (TUM/KITTI/g2o/maps).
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
