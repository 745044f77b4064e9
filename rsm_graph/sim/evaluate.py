"""Scoring a run on a simulated log: trajectory error against the ground truth, and the front end's
dynamic-point labels against the simulator's per-beam mover labels.

The dynamic-point check replays what the front end does on every ``step``-th scan: the temporal
persistence filter (fed with the *estimated* poses, as a running system would be) gives prior weights,
then ``match_scans`` against the previous replayed scan, guessed from the estimate, marks
``MatchResult.dynamic``. Every valid beam is one point (no downsampling), so each flag compares
directly with the beam's label.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import se2

#: the plain pipeline the robust default is compared with: L2 in the matcher (no robust final stage) and in
#: the back end, and no edge policy (every match enters the graph with its own covariance, whatever its quality)
BASELINE_OVERRIDES = {"matcher": {"kernel": "l2", "final_kernel": "none"}, "backend": {"kernel": "none"},
                      "edge_policy": {"enabled": False}}


@dataclass(frozen=True)
class Detection:
    """Precision / recall of the dynamic-point flags over the evaluated beams."""

    precision: float
    recall: float
    true_positives: int
    false_positives: int
    false_negatives: int
    scans: int
    points: int
    mover_points: int

    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r > 0 else float("nan")


def detection_scores(flags: np.ndarray, truth: np.ndarray, scans: int = 0) -> Detection:
    """Precision and recall of boolean ``flags`` against boolean ``truth`` (same shape)."""
    flags, truth = np.asarray(flags, bool), np.asarray(truth, bool)
    tp = int(np.count_nonzero(flags & truth))
    fp = int(np.count_nonzero(flags & ~truth))
    fn = int(np.count_nonzero(~flags & truth))
    return Detection(precision=tp / (tp + fp) if tp + fp else float("nan"),
                     recall=tp / (tp + fn) if tp + fn else float("nan"), true_positives=tp,
                     false_positives=fp, false_negatives=fn, scans=scans, points=int(flags.size),
                     mover_points=int(np.count_nonzero(truth)))


def frontend_dynamic_flags(scans, poses: np.ndarray, match_config, step: int = 5):
    """Replay the front end on every ``step``-th scan; yield (scan index, valid-beam mask, the match's
    dynamic flags, the persistence filter's own dynamic flags).

    ``poses`` (N, 3) are the estimated world_T_laser of every scan (e.g. a run's trajectory).
    """
    from ..frontend.matcher import match_scans
    from ..frontend.persistence import PersistenceFilter

    persistence = PersistenceFilter(match_config.persistence)
    prev = None
    for k in range(0, len(scans), step):
        scan = scans[k]
        pts = scan.points()
        persisted = persistence.update(pts, poses[k]) if len(pts) else None
        if prev is not None and len(pts) >= 10 and len(prev[1]) >= 10:
            guess = se2.between(poses[prev[0]], poses[k])
            res = match_scans(pts, prev[1], guess, match_config, prior_weights=persisted.weights)
            yield k, np.asarray(scan.valid, bool), np.asarray(res.dynamic, bool), persisted.dynamic
        prev = (k, pts)


def dynamic_detection(scans, poses: np.ndarray, labels: np.ndarray, match_config,
                      step: int = 5) -> tuple[Detection, Detection]:
    """Score the dynamic flags against ``labels`` (N, B: True where a beam hit a mover): those of the
    match (``MatchResult.dynamic``) and those of the persistence filter alone."""
    match_flags, filter_flags, truth = [], [], []
    for k, valid, dyn, persisted in frontend_dynamic_flags(scans, poses, match_config, step):
        match_flags.append(dyn)
        filter_flags.append(persisted)
        truth.append(labels[k][valid])
    if not truth:
        empty = detection_scores(np.zeros(0, bool), np.zeros(0, bool))
        return empty, empty
    t = np.concatenate(truth)
    return (detection_scores(np.concatenate(match_flags), t, scans=len(truth)),
            detection_scores(np.concatenate(filter_flags), t, scans=len(truth)))


def score_trajectory(stamps, poses, gt_stamps, gt, relations) -> dict:
    """ATE (after SE(2) alignment) against the ground truth at every one of its stamps, and the relation
    error; an estimate that misses ground-truth stamps is an error, not a silently smaller sample."""
    from ..errors import RsmError
    from ..metrics import associate, ate, relation_error

    i, j = associate(stamps, gt_stamps)
    if len(i) < len(gt_stamps):
        raise RsmError(f"the trajectory misses {len(gt_stamps) - len(i)} of {len(gt_stamps)} ground-truth stamps")
    a = ate(np.asarray(poses)[i], np.asarray(gt)[j])
    r = relation_error(stamps, poses, relations)
    return {"ate_rmse_m": float(a.rmse), "ate_max_m": float(a.max), "rel_trans_m": float(r.trans_mean),
            "rel_rot_deg": float(r.rot_mean_deg), "relations_used": int(r.n_used)}


def run_trajectory(log_path: str, config_path: str | None = None, overrides: dict | None = None):
    """Run the pipeline (config file + ``overrides``) without writing outputs: (stamps, poses, report).

    Arrays and the frozen report only (picklable), so that it can run in a worker process.
    """
    from ..pipeline import load_config, run_pipeline

    result = run_pipeline(log_path, load_config(config_path, overrides), progress=False)
    return result.stamps, result.poses, result.report
