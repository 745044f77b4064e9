"""GTSAM pose-graph back end: noise models, graph assembly, edge policy, loop closures, optimisers."""
