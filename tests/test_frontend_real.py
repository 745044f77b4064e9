"""Real scans: consecutive keyframes of a SLAM-corrected Radish log against its corrected poses."""
import numpy as np

from rsm_graph import match_scans, se2


def test_consecutive_keyframes_of_a_corrected_log(shared_data):
    from rsm_graph.io.scans import read_scans

    log = shared_data / "radish-corrected" / "freiburg-079-corrected.log.gz"
    frames = []
    for sc in read_scans(log, check_stamps=False):
        if sc.odom is not None:
            frames.append((sc.points(), se2.compose(se2.from_pose2(sc.odom), se2.from_pose2(sc.laser_offset))))
        if len(frames) == 21:
            break
    errs, rots = [], []
    prev = np.zeros(3)
    for (tgt, pa), (src, pb) in zip(frames, frames[1:]):
        r = match_scans(src, tgt, prev)        # constant-velocity guess: our previous estimate
        prev = r.pose_vector()
        e = se2.between(se2.between(pa, pb), prev)
        errs.append(np.hypot(e[0], e[1]))
        rots.append(abs(e[2]))
        assert np.isfinite(r.covariance).all()
    # the benchmark measures a few cm / a few tenths of a degree on these logs
    assert np.median(errs) < 0.08
    assert np.rad2deg(np.median(rots)) < 1.0
