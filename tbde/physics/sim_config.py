"""A physics episode's settings (`SimConfig`): the engine and robot, the controller, the team's communication
and the episode's rules (its measures: `tbde.physics.metrics`; its planner: `tbde.physics.deploy`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from tbde.config import check_keys, need
from tbde.physics.config import PhysicsConfig
from tbde.physics.control import ControlConfig
from tbde.world.config import PAPER_AREA_M2, PAPER_TIME_CAP_S


@dataclass
class SimConfig:
    """The physics episode: engine and robot (`physics`), controller, team communication, episode rules."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    comm_range_m: float = 5.0  # math.inf: always in contact
    comm_rate_hz: float = 2.0
    # Paths are planned on the robot's map inflated by its radius plus this margin (tracking error, noise).
    safety_margin_m: float = 0.1
    replan_s: float = 1.0  # replan the path to the goal this often (the map changes under it)
    retry_s: float = 1.0  # a robot left without a goal asks again this often
    max_stuck_per_goal: int = 3  # then the goal is given up and the robot asks for another
    completion_coverage: float = 0.99  # of the true free space reachable from the starts
    # None: twice the grid world's cap (300 s for the paper's 22.2 m maps, scaled with area).
    max_time_s: float | None = None
    odometry_noise: float = 0.0  # 0: poses from the simulator; else drift std (m per m, rad per rad)
    seed_offset: int = 0

    def __post_init__(self):
        if isinstance(self.physics, dict):
            self.physics = PhysicsConfig.from_dict(self.physics)
        if isinstance(self.control, dict):
            check_keys("control config", ControlConfig, self.control)
            self.control = ControlConfig(**self.control)
        need(isinstance(self.comm_range_m, int | float) and self.comm_range_m >= 0, "comm_range_m",
             ">= 0 (inf: unlimited)", self.comm_range_m)
        for name in ("comm_rate_hz", "replan_s", "retry_s"):
            value = getattr(self, name)
            need(isinstance(value, int | float) and 0 < value < math.inf, name, "a finite number > 0", value)
        need(0 <= self.safety_margin_m < 1, "safety_margin_m", "in [0, 1) m", self.safety_margin_m)
        need(isinstance(self.max_stuck_per_goal, int) and self.max_stuck_per_goal >= 1, "max_stuck_per_goal",
             "an integer >= 1", self.max_stuck_per_goal)
        need(0 < self.completion_coverage <= 1, "completion_coverage", "in (0, 1]", self.completion_coverage)
        need(self.max_time_s is None or self.max_time_s > 0, "max_time_s", "> 0 or None", self.max_time_s)
        need(0 <= self.odometry_noise < 1, "odometry_noise", "in [0, 1)", self.odometry_noise)
        steps = 1.0 / (self.control.rate_hz * self.physics.timestep_s)
        need(abs(steps - round(steps)) < 1e-6 and round(steps) >= 1, "control.rate_hz",
             f"a rate whose period is a whole number of physics steps ({self.physics.timestep_s} s)",
             self.control.rate_hz)
        # The LiDAR and the map exchange run every k-th control period: their rates divide the control rate.
        rates = (("physics.lidar.rate_hz", self.physics.lidar.rate_hz), ("comm_rate_hz", self.comm_rate_hz))
        for name, rate in rates:
            k = self.control.rate_hz / rate
            need(abs(k - round(k)) < 1e-6 and round(k) >= 1, name,
                 f"the control rate ({self.control.rate_hz} Hz) divided by a whole number", rate)

    @property
    def planning_radius_m(self) -> float:
        return self.physics.robot.radius_m + self.safety_margin_m

    def time_cap_s(self, area_m2: float) -> float:
        if self.max_time_s is not None:
            return self.max_time_s
        return 2 * PAPER_TIME_CAP_S * area_m2 / PAPER_AREA_M2
