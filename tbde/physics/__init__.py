"""The physics engine (issue 13, paper section 6.2): the exploration team in MuJoCo.

`build_scene` compiles a map into static wall boxes plus differential-drive robots; `Lidar` casts their
scans with `mujoco.mj_multiRay`; `LogOddsMap` turns scans into occupancy maps that `merge` shares;
`tbde.physics.control` drives the robots along their paths; `tbde.physics.harness.PhysicsEpisode` runs an
episode (`sim_config.SimConfig` in, `metrics.PhysicsMetrics` out) with any method through the planner API
(`deploy.physics_planner`); `tbde.physics.render` draws it. tbde-sim's Table 3 experiment lives beside
tbde-eval's: `tbde.evaluation.sim_protocol`, `sim_run_config` and `sim_report`.
"""

from tbde.physics.config import LidarConfig, MappingConfig, PhysicsConfig, RobotConfig
from tbde.physics.lidar import Lidar
from tbde.physics.mapping import LogOddsMap, merge
from tbde.physics.scene import SceneIndex, build_scene, cell_to_xy, place_robots, wall_boxes, xy_to_cell

__all__ = [
    "Lidar", "LidarConfig", "LogOddsMap", "MappingConfig", "PhysicsConfig", "RobotConfig", "SceneIndex",
    "build_scene", "cell_to_xy", "merge", "place_robots", "wall_boxes", "xy_to_cell",
]
