"""Writing a ROS 2 bag folder (SQLite 3 or MCAP storage) with ``rosbags``, atomically: the one mechanism
behind the exporter (:mod:`.ros2_export`) and the simulator's bags (:mod:`rsm_graph.sim.bag`)."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from ..atomic import atomic_directory

STORAGE = ("sqlite3", "mcap")


def yaw_quaternion(T, yaw: float):
    """geometry_msgs/Quaternion of a rotation by ``yaw`` about z (``T``: a typestore's types)."""
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def write_bag_folder(path, storage: str, fill: Callable) -> Path:
    """Create the ROS 2 bag folder ``path`` with ``fill(writer, typestore)`` writing its messages; the folder
    appears complete or not at all."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if storage not in STORAGE:
        raise ValueError(f"storage must be one of {', '.join(STORAGE)}, not {storage!r}")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    path = Path(path).absolute()
    path.parent.mkdir(parents=True, exist_ok=True)
    # rosbags names the storage file after the bag folder: write it under its final name in a staging
    # folder, then move its entries into the atomic output folder
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        with Writer(staging / path.name, version=8, storage_plugin=plugin) as writer:
            fill(writer, ts)
        with atomic_directory(path, "ros2-bag") as tmp:
            for entry in (staging / path.name).iterdir():
                os.replace(entry, tmp / entry.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return path
