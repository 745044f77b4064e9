"""The incremental (iSAM2) re-optimisation: it reaches the batch optimum of the same problem (the kernel on
loop closures only, sequential edges Gaussian), whether the graph arrives at once or in pieces, and it closes
a loop after long drift (graduated kernel on new edges)."""
from __future__ import annotations

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.backend.graph import to_gtsam
from rsm_graph.backend.incremental import IncrementalSolver
from rsm_graph.backend.optimize import BackendConfig, optimize
from rsm_graph.graph import PoseGraph

ODOM = np.diag([0.05 ** 2, 0.05 ** 2, np.radians(1.0) ** 2])
LOOP = np.diag([0.02 ** 2, 0.02 ** 2, np.radians(0.5) ** 2])


def _laps(laps: int = 2, n_side: int = 6, under_turn_deg: float = 2.0):
    """True poses driving ``laps`` times around a square, the odometry under-turning every corner, and the
    loop closures (each keyframe of a later lap to the same corner keyframe of the first one)."""
    truth = [np.zeros(3)]
    for k in range(4 * n_side * laps):
        turn = np.pi / 2 if (k + 1) % n_side == 0 else 0.0
        truth.append(se2.compose(truth[-1], [1.0, 0.0, turn]))
    truth = np.array(truth)
    est, meas = [truth[0]], []
    for k in range(len(truth) - 1):
        z = se2.between(truth[k], truth[k + 1])
        if abs(z[2]) > 1.0:
            z = z - [0.0, 0.0, np.radians(under_turn_deg)]
        meas.append(z)
        est.append(se2.compose(est[-1], z))
    lap = 4 * n_side
    loops = [(k - lap, k) for k in range(lap, len(truth)) if k % 3 == 0]
    return truth, np.array(est), meas, loops


def _graph(est, meas, loops, truth, upto: int, g: PoseGraph | None = None) -> PoseGraph:
    """Nodes 0..upto with their odometry edges, and the loops whose new end is at most ``upto``; extends
    ``g`` (nodes already in it keep their current poses)."""
    g = g or PoseGraph()
    for k in range(upto + 1):
        if k not in g.nodes:
            g.add_node(k, est[k] if k == 0 else se2.compose(g.nodes[k - 1], meas[k - 1]))
            if k:
                g.add_edge(k - 1, k, meas[k - 1], ODOM, "odometry")
    have = {(e.i, e.j) for e in g.edges if e.kind == "loop"}
    for i, j in loops:
        if j <= upto and (i, j) not in have:
            g.add_edge(i, j, se2.between(truth[i], truth[j]), LOOP, "loop")
    return g


def _errors(poses, truth):
    return np.hypot(*(poses[:, :2] - truth[: len(poses), :2]).T)


def _cost(g: PoseGraph, cfg: BackendConfig, poses) -> float:
    """The graph's (robust) cost at ``poses``, as the batch solve minimises it."""
    import gtsam

    fg, values, _ = to_gtsam(g, cfg.kernel, cfg.kernel_constant, tuple(cfg.robust_edges))
    for k, p in zip(sorted(g.nodes), poses):
        values.update(k, gtsam.Pose2(*p))
    return fg.error(values)


def _same_optimum(g, cfg, poses, batch, truth):
    """Same cost as the batch optimum (to 0.1 %) and as close to the truth (to a millimetre): the robust
    cost has nearly flat directions, so the poses themselves may differ by more than that."""
    assert _cost(g, cfg, poses) <= batch.final_error * 1.001
    assert abs(_errors(poses, truth).max() - _errors(batch.poses, truth).max()) < 1e-3


@pytest.mark.parametrize("graduated", [True, False])
def test_incremental_reaches_the_batch_optimum_of_the_whole_graph(graduated):
    truth, est, meas, loops = _laps()
    g = _graph(est, meas, loops, truth, len(truth) - 1)
    keys, poses = IncrementalSolver(BackendConfig(graduated=graduated)).update(g)
    cfg = BackendConfig(graduated=graduated, robust_edges=("loop",))  # the problem it solves
    batch = optimize(g, cfg)
    assert keys == batch.keys
    _same_optimum(g, cfg, poses, batch, truth)
    if graduated:  # the drifted chain (metres off) is closed, up to what the biased odometry leaves
        assert _errors(poses, truth).max() < 0.15 * _errors(est, truth).max()


def test_incremental_in_pieces_matches_one_batch_solve_and_adds_only_what_is_new():
    truth, est, meas, loops = _laps()
    n = len(truth) - 1
    drift_before = _errors(est, truth).max()
    assert drift_before > 1.0
    cfg = BackendConfig(robust_edges=("loop",))
    solver, g = IncrementalSolver(BackendConfig()), None
    for upto in (30, 31, 36, 42, n):   # the second lap's loops arrive while the graph grows
        g = _graph(est, meas, loops, truth, upto, g)
        keys, poses = solver.update(g)
        assert keys == tuple(range(upto + 1))
        for k, p in zip(keys, poses):
            g.nodes[k] = p   # as the loop closer does: new nodes start from the corrected estimate
    # the same graph solved at once, in batch, from the odometry chain
    batch = optimize(_graph(est, meas, loops, truth, n), cfg)
    _same_optimum(g, cfg, poses, batch, truth)
    assert _errors(poses, truth).max() < 0.15 * drift_before


def test_incremental_without_kernel_and_with_nothing_new_keeps_the_solution():
    truth, est, meas, loops = _laps(laps=2)
    g = _graph(est, meas, loops, truth, len(truth) - 1)
    cfg = BackendConfig(kernel="none")
    solver = IncrementalSolver(cfg)
    _, first = solver.update(g)
    _, again = solver.update(g)
    np.testing.assert_allclose(again, first, atol=1e-9)
    np.testing.assert_allclose(first, optimize(g, cfg).poses, atol=1e-6)


def test_incremental_kernel_on_loops_bounds_a_wrong_loop_closure():
    truth, est, meas, loops = _laps()
    n = len(truth) - 1
    solver, g = IncrementalSolver(BackendConfig()), None
    for upto in (30, n):
        g = _graph(est, meas, loops, truth, upto, g)
        if upto == n:  # a false loop closure: node n "seen" 3 m off the start
            g.add_edge(0, n, np.array([3.0, 0.0, 0.5]), LOOP, "loop")
        keys, poses = solver.update(g)
        for k, p in zip(keys, poses):
            g.nodes[k] = p
    clean = IncrementalSolver(BackendConfig()).update(_graph(est, meas, loops, truth, n))[1]
    assert _errors(poses, truth).max() < _errors(clean, truth).max() + 0.05
    # without the kernel the same loop drags the graph by metres
    l2 = IncrementalSolver(BackendConfig(kernel="none"))
    g2 = _graph(est, meas, loops, truth, n)
    g2.add_edge(0, n, np.array([3.0, 0.0, 0.5]), LOOP, "loop")
    assert _errors(l2.update(g2)[1], truth).max() > 1.0
