"""Configuration of the physics harness (issue 13): the robot body, its LiDAR and its log-odds map.

Every dataclass validates itself in ``__post_init__``; a bad value raises `ConfigError` (a ValueError)
naming the field and what is allowed. Distances in metres, times in seconds, angles in radians.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field
from typing import Any

from tbde.config import ConfigError, check_keys, need

__all__ = ["LidarConfig", "MappingConfig", "PhysicsConfig", "RobotConfig", "WHEEL_HALF_WIDTH_M",
           "CHASSIS_CLEARANCE_M"]

#: half the width of a wheel; the wheels sit inside the chassis footprint
WHEEL_HALF_WIDTH_M = 0.01
#: gap between the floor and the chassis bottom (the wheels and casters carry the robot)
CHASSIS_CLEARANCE_M = 0.015


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _positive(prefix: str, obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        need(_is_real(value) and 0 < value < math.inf, f"{prefix}.{name}", "a finite number > 0", value)


@dataclass
class RobotConfig:
    """A small indoor differential-drive robot.

    Sized like a Kobuki / TurtleBot 2 base (23 cm between the wheels, 3.5 cm wheels), but with the
    exploration world's 0.15 m footprint radius and driven at the paper's 1 m/s top speed.
    ``wheel_torque_nm`` is the torque limit of each wheel motor; None gives 1.5 x what reaching
    ``max_accel_mps2`` needs (mass x accel x wheel radius / 2), so the limit, not the velocity servo,
    shapes how the robot speeds up and slows down.
    """

    radius_m: float = 0.15
    height_m: float = 0.12
    mass_kg: float = 3.0
    wheel_radius_m: float = 0.035
    wheel_base_m: float = 0.23  # distance between the two wheels
    max_speed_mps: float = 1.0
    max_turn_rate_rps: float = 3.0
    max_accel_mps2: float = 1.5
    max_turn_accel_rps2: float = 6.0
    wheel_torque_nm: float | None = None
    wheel_friction: float = 1.0

    def __post_init__(self) -> None:
        _positive("robot", self, ("radius_m", "height_m", "mass_kg", "wheel_radius_m", "wheel_base_m",
                                  "max_speed_mps", "max_turn_rate_rps", "max_accel_mps2",
                                  "max_turn_accel_rps2", "wheel_friction"))
        need(self.wheel_base_m / 2 + WHEEL_HALF_WIDTH_M <= self.radius_m, "robot.wheel_base_m",
             f"<= 2 * (radius_m - {WHEEL_HALF_WIDTH_M}) (wheels inside the chassis)", self.wheel_base_m)
        need(CHASSIS_CLEARANCE_M < self.wheel_radius_m, "robot.wheel_radius_m",
             f"> the chassis clearance {CHASSIS_CLEARANCE_M} m (the wheels reach the floor)",
             self.wheel_radius_m)
        need(2 * self.wheel_radius_m <= CHASSIS_CLEARANCE_M + self.height_m, "robot.wheel_radius_m",
             "<= (clearance + height_m) / 2 (wheels do not stick out of the chassis top)",
             self.wheel_radius_m)
        needed = self.mass_kg * self.max_accel_mps2 * self.wheel_radius_m / 2
        # None stays None (a config printed or changed later still follows mass and acceleration).
        need(self.wheel_torque_nm is None or (_is_real(self.wheel_torque_nm)
                                              and needed <= self.wheel_torque_nm < math.inf),
             "robot.wheel_torque_nm", f"null or finite and >= {needed:.4g} (what max_accel_mps2 needs)",
             self.wheel_torque_nm)

    @property
    def torque_limit_nm(self) -> float:
        """Each wheel motor's torque limit: ``wheel_torque_nm``, or 1.5 x what ``max_accel_mps2`` needs."""
        if self.wheel_torque_nm is not None:
            return float(self.wheel_torque_nm)
        return 1.5 * self.mass_kg * self.max_accel_mps2 * self.wheel_radius_m / 2

    @property
    def max_wheel_speed_rps(self) -> float:
        """Wheel angular speed at the top linear speed."""
        return self.max_speed_mps / self.wheel_radius_m


@dataclass
class LidarConfig:
    """A planar 360-degree scanner at ``sensor_height_m`` above the floor.

    Each return gets Gaussian range noise; with probability ``dropout`` it is lost and reported like
    no return (``inf``). The sensor height must lie inside the chassis so robots see each other.
    """

    n_rays: int = 720
    range_m: float = 12.0
    noise_std_m: float = 0.01
    dropout: float = 0.01
    rate_hz: float = 5.0
    sensor_height_m: float = 0.1

    def __post_init__(self) -> None:
        need(isinstance(self.n_rays, numbers.Integral) and not isinstance(self.n_rays, bool)
             and 1 <= self.n_rays <= 100_000, "lidar.n_rays", "an integer in 1..100000", self.n_rays)
        _positive("lidar", self, ("range_m", "rate_hz", "sensor_height_m"))
        need(_is_real(self.noise_std_m) and 0 <= self.noise_std_m < math.inf, "lidar.noise_std_m",
             "a finite number >= 0", self.noise_std_m)
        need(_is_real(self.dropout) and 0 <= self.dropout < 1, "lidar.dropout", "in [0, 1)", self.dropout)


@dataclass
class MappingConfig:
    """Log-odds occupancy mapping.

    A return adds ``l_hit`` to its end cell and ``l_miss`` to the cells the ray crossed; values are
    clamped to [l_min, l_max] so the map can still change its mind. A cell is occupied when
    l >= l_occupied and free when l <= l_free, unknown in between. The defaults make ONE hit
    (0.85) occupied and TWO misses (-0.8) free, while a hit and a miss (0.45) stay unknown.
    ``hit_window_cells`` is the half-width (in cells) of a return's range uncertainty: about 3 x
    the LiDAR's range noise. Cells wholly before it are misses; the cell entered across the one cell
    boundary inside it is the hit, so a hit on a wall face lands in the wall cell and not in the free
    cell in front of it (see `tbde.physics.mapping`). 0.3 cell is 3 sigma of the default 1 cm noise on
    0.1 m cells: over 30 random maps, 5 scans each, 0.25 left 5 cells wrong and 0.3 none.
    """

    l_hit: float = 0.85
    l_miss: float = -0.4
    l_min: float = -4.0
    l_max: float = 4.0
    l_occupied: float = 0.8
    l_free: float = -0.75
    hit_window_cells: float = 0.3

    def __post_init__(self) -> None:
        for name in ("l_hit", "l_miss", "l_min", "l_max", "l_occupied", "l_free", "hit_window_cells"):
            value = getattr(self, name)
            need(_is_real(value) and math.isfinite(value), f"mapping.{name}", "a finite number", value)
        need(self.l_hit > 0, "mapping.l_hit", "> 0", self.l_hit)
        need(self.l_miss < 0, "mapping.l_miss", "< 0", self.l_miss)
        need(self.l_min < 0, "mapping.l_min", "< 0", self.l_min)
        need(self.l_max > 0, "mapping.l_max", "> 0", self.l_max)
        need(0 < self.l_occupied <= self.l_max, "mapping.l_occupied", f"in (0, l_max={self.l_max}]",
             self.l_occupied)
        need(self.l_min <= self.l_free < 0, "mapping.l_free", f"in [l_min={self.l_min}, 0)", self.l_free)
        need(0 <= self.hit_window_cells < 1, "mapping.hit_window_cells", "in [0, 1)", self.hit_window_cells)


_NESTED = {"robot": RobotConfig, "lidar": LidarConfig, "mapping": MappingConfig}


@dataclass
class PhysicsConfig:
    """The whole harness: the MuJoCo time step and the nested robot, LiDAR and mapping settings."""

    timestep_s: float = 0.01
    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)

    def __post_init__(self) -> None:
        need(_is_real(self.timestep_s) and 0 < self.timestep_s <= 0.05, "timestep_s", "in (0, 0.05]",
             self.timestep_s)
        for name, cls in _NESTED.items():
            value = getattr(self, name)
            if isinstance(value, dict):
                setattr(self, name, _nested_from_dict(name, cls, value))
            elif not isinstance(value, cls):
                raise ConfigError(f"{name} must be a {cls.__name__} or a dict, got {type(value).__name__}")

    @classmethod
    def from_dict(cls, values: dict) -> PhysicsConfig:
        """Build from a plain mapping (a Hydra config section); unknown keys are an error naming them."""
        check_keys("physics config", cls, values)
        return cls(**values)

    def to_dict(self) -> dict:
        return asdict(self)


def _nested_from_dict(name: str, cls: type, values: dict) -> Any:
    check_keys(f"{name} config", cls, values)
    return cls(**values)
