"""The physics harness (issue 13): MuJoCo robots with wheels, contacts and ray-cast LiDAR on a GridMap.

`build_scene` compiles a map into static wall boxes plus differential-drive robots; `Lidar` casts their
scans with `mujoco.mj_multiRay`; `LogOddsMap` turns scans into occupancy maps that `merge` shares.
"""

from tbde.physics.config import LidarConfig, MappingConfig, PhysicsConfig, RobotConfig
from tbde.physics.lidar import Lidar
from tbde.physics.mapping import LogOddsMap, merge
from tbde.physics.scene import SceneIndex, build_scene, cell_to_xy, place_robots, wall_boxes, xy_to_cell

__all__ = [
    "Lidar", "LidarConfig", "LogOddsMap", "MappingConfig", "PhysicsConfig", "RobotConfig", "SceneIndex",
    "build_scene", "cell_to_xy", "merge", "place_robots", "wall_boxes", "xy_to_cell",
]
