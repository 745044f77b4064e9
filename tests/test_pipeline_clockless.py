"""Logs without a usable clock (SLAM-corrected CARMEN logs stamped 0): refused by default, with a message
that says how to proceed; run in file order with `sensor.check_stamps: false`."""
import numpy as np

from rsm_graph.cli import main

NO_PICTURES = "output:\n  map: false\n  png: false\n"


def test_clockless_log_needs_check_stamps_off(shared_data, tmp_path, capsys):
    log = shared_data / "radish-corrected" / "orebro-corrected.log.gz"
    strict = tmp_path / "strict.yaml"
    strict.write_text(NO_PICTURES)
    assert main(["run", str(log), "--config", str(strict), "--out", str(tmp_path / "a"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "orebro-corrected.log.gz:" in err and "check_stamps" in err
    assert not (tmp_path / "a").exists()

    loose = tmp_path / "loose.yaml"
    loose.write_text("sensor:\n  check_stamps: false\n" + NO_PICTURES)
    assert main(["run", str(log), "--config", str(loose), "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    # read_tum (rightly) refuses repeated stamps, so read the columns directly
    rows = np.loadtxt(tmp_path / "b" / "trajectory.tum")
    poses = rows[:, 1:3]
    assert len(poses) == 237 and np.all(np.isfinite(poses))
    # the robot really moves in this log: the estimate is not stuck at the origin
    assert np.ptp(poses[:, 0]) > 1.0 or np.ptp(poses[:, 1]) > 1.0
    # and follows the log's own (SLAM-corrected) laser poses, in file order, over its 220 m
    from rsm_graph.io.scans import read_scans
    from rsm_graph.metrics import ate

    reference = np.array([s.log_pose for s in read_scans(log, check_stamps=False)])
    est = np.column_stack((rows[:, 1:3], 2 * np.arctan2(rows[:, 6], rows[:, 7])))
    assert ate(est, reference).rmse < 0.25
