"""GTSAM pose-graph back end: noise models, the graph as factors, edge policy, loop closures and the loop
closer, optimisers, consistency checks."""
