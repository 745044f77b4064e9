"""Relation metric, ATE and RPE: conventions pinned with known transforms and the real benchmark."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.errors import InputError
from rsm_graph.io.relations import Relations, read_relations
from rsm_graph.metrics import align_se2, associate, ate, nearest_index, relation_error, rpe

from plain_rosbags import scan_stamps_and_odometry


def _random_traj(n=50, seed=0):
    rng = np.random.default_rng(seed)
    steps = np.column_stack([rng.uniform(0.1, 0.5, n), rng.normal(0, 0.05, n), rng.normal(0, 0.2, n)])
    poses = [np.zeros(3)]
    for s in steps[1:]:
        poses.append(se2.compose(poses[-1], s))
    return np.array(poses)


def test_read_relations_parses_planar_part_and_skips_comments(tmp_path):
    p = tmp_path / "r.relations"
    p.write_text("# header\n1.5 2.0 0.4 -0.1 0 0 0 0.3\n\n2.0 3.0 1 2 9 9 9 4.0\n")
    rel = read_relations(p)
    np.testing.assert_allclose(rel.t1, [1.5, 2.0])
    np.testing.assert_allclose(rel.t2, [2.0, 3.0])
    np.testing.assert_allclose(rel.rel[0], [0.4, -0.1, 0.3])
    assert rel.rel[1, 2] == pytest.approx(4.0 - 2 * np.pi)  # yaw wrapped to (-π, π]
    assert len(rel) == 2


@pytest.mark.parametrize("text, line, needle", [
    ("1 2 3 4 5 6 7\n", 1, "expected 8 fields"),
    ("# ok\n1 2 3 4 5 6 7 x\n", 2, "('x') of relation"),
    ("1 2 3 4 5 6 7 nan\n", 1, "non-finite"),
    ("# only comments\n", None, "no relations"),
])
def test_read_relations_errors_name_file_and_line(tmp_path, text, line, needle):
    p = tmp_path / "bad.relations"
    p.write_text(text)
    with pytest.raises(InputError) as exc:
        read_relations(p)
    msg = str(exc.value)
    assert needle in msg
    assert msg.startswith(f"{p}:{line}:" if line else f"{p}:")


def test_read_relations_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_relations(tmp_path / "nope.relations")


def test_relation_error_zero_for_perfect_trajectory_and_exact_for_known_error():
    poses = _random_traj()
    stamps = np.arange(len(poses)) * 0.1 + 100.0
    i1, i2 = np.arange(0, 40), np.arange(5, 45)
    rel = Relations(stamps[i1], stamps[i2], se2.between(poses[i1], poses[i2]))
    r = relation_error(stamps, poses, rel)
    assert r.n_used == 40 and r.n_missing == 0
    assert r.trans_mean < 1e-12 and r.rot_mean_deg < 1e-10

    # Perturb pose 44 on the right by a known delta: the relation (39, 44) then has error exactly delta,
    # because error = rel⁻¹ ∘ (p39⁻¹ ∘ p44 ∘ δ) = δ. All other relations stay exact.
    delta = np.array([0.3, -0.4, np.radians(2.0)])
    bad = poses.copy()
    bad[44] = se2.compose(poses[44], delta)
    r = relation_error(stamps, bad, rel)
    assert r.trans_mean == pytest.approx(0.5 / 40)
    assert r.rot_mean_deg == pytest.approx(2.0 / 40)
    assert r.trans2_mean == pytest.approx(0.25 / 40)
    assert r.rot2_mean == pytest.approx(4.0 / 40)
    assert r.trans_std == pytest.approx(np.std([0.5] + [0.0] * 39))


def test_relation_error_direction_matters():
    # relation is the pose of t2 in the frame of t1, not the reverse: a swapped trajectory must not score 0
    poses = np.array([[0, 0, 0], [1, 0, np.pi / 2]])
    rel = Relations(np.array([0.0]), np.array([1.0]), np.array([[1.0, 0.0, np.pi / 2]]))
    assert relation_error([0.0, 1.0], poses, rel).trans_mean < 1e-12
    swapped = Relations(np.array([1.0]), np.array([0.0]), np.array([[1.0, 0.0, np.pi / 2]]))
    assert relation_error([0.0, 1.0], poses, swapped).trans_mean > 1.0


def test_relation_error_matches_stamps_within_tolerance_and_counts_missing():
    poses = _random_traj(10)
    stamps = np.arange(10, dtype=float)
    rel = Relations(np.array([0.0004, 2.0, 3.0]), np.array([1.0, 5.002, 4.0]),
                    np.array([se2.between(poses[0], poses[1]), np.zeros(3), se2.between(poses[3], poses[4])]))
    r = relation_error(stamps[::-1].copy(), poses[::-1].copy(), rel)  # unsorted stamps are fine
    assert (r.n_used, r.n_missing) == (2, 1)
    assert r.trans_mean < 1e-12
    np.testing.assert_array_equal(nearest_index(stamps, [0.4, 0.6, 9.0005, 9.1], 1e-3), [-1, -1, 9, -1])


def test_relation_error_no_match_gives_nan_not_crash():
    rel = Relations(np.array([50.0]), np.array([51.0]), np.zeros((1, 3)))
    r = relation_error(np.arange(3.0), np.zeros((3, 3)), rel)
    assert r.n_used == 0 and r.n_missing == 1 and np.isnan(r.trans_mean)


def test_ate_recovers_known_alignment_exactly():
    ref = _random_traj(80, seed=3)
    T = np.array([12.0, -7.0, 2.5])  # estimate = T⁻¹ ∘ ref: same shape, different world frame
    est = se2.compose(se2.inverse(T), ref)
    a = ate(est, ref)
    np.testing.assert_allclose(a.alignment, T, atol=1e-9)
    assert a.rmse < 1e-9 and a.rot_rmse_deg < 1e-7
    assert ate(est, ref, align=False).rmse > 1.0


def test_ate_statistics_on_known_offsets():
    ref = np.column_stack([np.arange(4.0), np.zeros(4), np.zeros(4)])
    est = ref.copy()
    est[:, 1] = [1.0, -1.0, -1.0, 1.0]  # zero mean, uncorrelated with x: the best alignment is the identity
    a = ate(est, ref)
    assert a.rmse == pytest.approx(1.0) and a.max == pytest.approx(1.0) and a.median == pytest.approx(1.0)
    np.testing.assert_allclose(a.alignment, 0.0, atol=1e-12)


def test_align_se2_is_least_squares_optimum():
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(30, 3))
    est = se2.compose(np.array([1.0, 2.0, 0.7]), ref) + rng.normal(0, 0.05, (30, 3))
    T = align_se2(est, ref)

    def cost(t):
        return np.sum((se2.compose(t, est)[:, :2] - ref[:, :2]) ** 2)
    c0 = cost(T)
    for k in range(3):
        for h in (1e-4, -1e-4):
            d = np.zeros(3)
            d[k] = h
            assert cost(T + d) >= c0


def test_rpe_known_error_and_alignment_invariance():
    ref = _random_traj(20, seed=5)
    est = se2.compose(np.array([3.0, 4.0, 1.0]), ref)  # rigidly moved: RPE is zero
    assert rpe(est, ref).trans_rmse < 1e-9
    bad = ref.copy()
    bad[10:] = se2.compose(se2.compose(ref[9], np.array([0.0, 0.2, 0.0])), se2.between(ref[9], ref[10:]))
    r = rpe(bad, ref, delta=1)  # only the step 9→10 is wrong, by 0.2 m sideways
    assert r.n == 19 and r.trans_max == pytest.approx(0.2) and r.trans_mean == pytest.approx(0.2 / 19)
    with pytest.raises(ValueError):
        rpe(ref[:2], ref[:2], delta=2)


def test_associate():
    ia, ib = associate([0.0, 1.0, 2.0, 3.0], [1.0005, 3.0, 7.0], tol=1e-3)
    np.testing.assert_array_equal(ia, [1, 3])
    np.testing.assert_array_equal(ib, [0, 1])


def _bag_odometry_at_scans(bag: Path):
    """Raw odometry interpolated to the /scan header stamps, read with plain rosbags (independent of B)."""
    scan_t, odom_t, odom = scan_stamps_and_odometry(bag)
    k = np.clip(np.searchsorted(odom_t, scan_t), 1, len(odom_t) - 1)
    alpha = np.clip((scan_t - odom_t[k - 1]) / np.maximum(odom_t[k] - odom_t[k - 1], 1e-12), 0, 1)
    poses = np.array([se2.interpolate(odom[i - 1], odom[i], a) for i, a in zip(k, alpha)])
    return scan_t, poses


def test_raw_odometry_of_aces_matches_published_benchmark(shared_data):
    # Kümmerle et al. 2009 / issue 4: raw odometry of ACES scores 0.549 m / 2.2 deg.
    folder = shared_data / "radish" / "aces"
    stamps, poses = _bag_odometry_at_scans(folder / "aces.orig.bag")
    r = relation_error(stamps, poses, read_relations(folder / "aces.relations"))
    assert r.n_used == 1279 and r.n_missing == 0
    assert r.trans_mean == pytest.approx(0.549, abs=0.0015)
    assert r.rot_mean_deg == pytest.approx(2.2, abs=0.05)
