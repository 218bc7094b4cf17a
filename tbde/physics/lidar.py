"""A planar 360-degree LiDAR cast with MuJoCo's `mj_multiRay`: exact ranges to walls and other robots."""

from __future__ import annotations

import numbers

import mujoco
import numpy as np

from tbde.config import need
from tbde.physics.config import LidarConfig
from tbde.physics.scene import GROUP_ROBOTS, GROUP_WALLS, SceneIndex

__all__ = ["Lidar"]


class Lidar:
    """One scanner model shared by every robot of a scene.

    Rays start above the robot's body origin (under the chassis centre) at the fixed height
    ``config.sensor_height_m`` above the floor and stay horizontal: on flat ground the chassis barely
    tilts, and a level scan keeps the ranges exact for the tests.
    `angles` are relative to the robot's heading, counterclockwise from straight ahead.
    """

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, config: LidarConfig):
        need(isinstance(config, LidarConfig), "lidar", "a LidarConfig", type(config).__name__)
        lo, hi = index.chassis_z
        # Inside the chassis band so other robots' chassis are hit; below the wall tops so walls are.
        need(lo < config.sensor_height_m < min(hi, index.wall_height_m), "lidar.sensor_height_m",
             f"between the chassis bottom {lo} m and top {min(hi, index.wall_height_m)} m",
             config.sensor_height_m)
        self.model = model
        self.index = index
        self.config = config
        n = config.n_rays
        self.angles = np.arange(n, dtype=np.float64) * (2 * np.pi / n)
        # Walls and robot chassis only: not the floor, nor the wheels and casters.
        self._groups = np.zeros(6, dtype=np.uint8)
        self._groups[[GROUP_WALLS, GROUP_ROBOTS]] = 1
        self._vec = np.zeros((n, 3), dtype=np.float64)
        self._geomid = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n, dtype=np.float64)

    def _check_robot(self, robot: int) -> int:
        need(isinstance(robot, numbers.Integral) and not isinstance(robot, bool)
             and 0 <= robot < self.index.n_robots, "robot", f"an integer in 0..{self.index.n_robots - 1}",
             robot)
        return int(robot)

    def true_ranges(self, data: mujoco.MjData, robot: int) -> np.ndarray:
        """float64 (n_rays,): exact distance to the first wall or robot along each ray; inf past range_m."""
        robot = self._check_robot(robot)
        x, y, yaw = self.index.robot_poses(data)[robot]
        body = int(self.index.body_ids[robot])
        origin = np.array([x, y, self.config.sensor_height_m])
        a = yaw + self.angles
        self._vec[:, 0] = np.cos(a)
        self._vec[:, 1] = np.sin(a)
        mujoco.mj_multiRay(self.model, data, origin, self._vec.reshape(-1), self._groups, 1, body,
                           self._geomid, self._dist, None, self.config.n_rays, self.config.range_m)
        out = self._dist.copy()
        # -1 marks no hit; the cutoff prunes geoms by bounding volume, so also clip exact hits.
        out[(self._geomid < 0) | (out > self.config.range_m)] = np.inf
        return out

    def scan(self, data: mujoco.MjData, robot: int, rng: np.random.Generator) -> np.ndarray:
        """float64 (n_rays,): `true_ranges` with Gaussian noise and dropouts; inf means nothing within range,
        NaN a lost return (a real scanner's dropout says nothing about the space along the ray).

        Both noise and dropout draws are made for every ray, so the stream does not depend on the scene.
        """
        need(isinstance(rng, np.random.Generator), "rng", "a numpy.random.Generator", type(rng).__name__)
        ranges = self.true_ranges(data, robot)
        n = self.config.n_rays
        noise = rng.normal(0.0, self.config.noise_std_m, n)
        lost = rng.random(n) < self.config.dropout
        out = np.maximum(ranges + noise, 0.0)
        out[out > self.config.range_m] = np.inf
        out[lost] = np.nan
        return out
