"""Simulated logs as ROS 2 bags: our reader gets back exactly the scans, odometry and laser offset,
for both storage plugins, and the bytes are reproducible."""
import numpy as np
import pytest

from rsm_graph import se2
from rsm_graph.io.scans import read_scans
from rsm_graph.sim.bag import write_ros2_bag
from rsm_graph.sim.simulate import SimConfig, generate
from rsm_graph.sim.world import load_world


@pytest.fixture(scope="module")
def log():
    return generate(load_world("office"), SimConfig(duration=4.0), seed=6)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_reads_back_and_is_reproducible(log, tmp_path, storage):
    path = write_ros2_bag(log, tmp_path / "sim_ros2", storage)
    scans = list(read_scans(path))
    assert len(scans) == len(log.stamps)
    assert np.allclose([s.stamp for s in scans], log.stamps, atol=1e-9, rtol=0)
    # float32 on the wire: ranges agree to a micrometre
    assert np.allclose(np.array([s.ranges for s in scans]), log.ranges, atol=1e-5, rtol=0)
    assert np.allclose([s.odom_xyt() for s in scans], log.odom, atol=1e-9)
    assert np.allclose(se2.from_pose2(scans[0].laser_offset), log.lidar.offset_pose())
    assert np.allclose(scans[0].angles, log.lidar.angles(), atol=1e-6)
    files = sorted(p.name for p in path.iterdir())
    first = {f: (path / f).read_bytes() for f in files}
    write_ros2_bag(log, path, storage)
    assert {f: (path / f).read_bytes() for f in sorted(p.name for p in path.iterdir())} == first
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "staging folder left behind"


def test_unknown_storage_is_refused(log, tmp_path):
    with pytest.raises(ValueError, match="storage"):
        write_ros2_bag(log, tmp_path / "x", "zip")
    assert not (tmp_path / "x").exists()
