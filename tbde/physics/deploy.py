"""The planner API as the physics harness deploys it (`physics_planner`): any method, tuned to the robot's
body, its LiDAR, the team's radio and the log-odds maps' known / unknown split."""

from __future__ import annotations

from tbde.physics.sim_config import SimConfig
from tbde.planner import ExplorationPlanner


def physics_planner(method: str, n_robots: int, config: SimConfig, method_params: dict | None = None,
                    **planner_params) -> ExplorationPlanner:
    """The planner as the harness deploys it: the robot's planning radius, its LiDAR range, the team's
    communication range, and thresholds that read the log-odds maps' own known / unknown split."""
    phys = config.physics
    return ExplorationPlanner(method, n_robots, robot_radius_m=config.planning_radius_m,
                              sensor_range_m=phys.lidar.range_m, comm_range_m=config.comm_range_m,
                              speed_mps=phys.robot.max_speed_mps, free_threshold=50, occupied_threshold=51,
                              method_params=method_params, **planner_params)

