"""Following a global path on a robot with inertia: pure pursuit within velocity and acceleration limits,
wheel commands for a differential drive, and recovery when a robot is stuck or blocked by a teammate.

The global path comes from the project's planner on the robot's own mapped grid (inflated by its radius);
this file turns it into wheel speeds. Nothing here reads the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tbde.config import need
from tbde.physics.config import RobotConfig


@dataclass
class ControlConfig:
    """The local controller: pure pursuit (lookahead grows with speed), rotate in place past
    ``turn_in_place_rad`` of heading error, slow down to stop at the goal, and recovery."""

    rate_hz: float = 10.0
    lookahead_min_m: float = 0.2
    lookahead_gain_s: float = 0.45  # lookahead = clamp(gain * speed, min, max)
    lookahead_max_m: float = 1.0
    turn_in_place_rad: float = 1.0
    goal_tolerance_m: float = 0.2
    max_lateral_accel_mps2: float = 1.0  # v^2 * curvature on the pursuit arc
    min_turn_speed_mps: float = 0.2  # the arc's turn rate is taken at least at this speed (turning from rest)
    stop_distance_m: float = 0.2  # from the sensor (the robot's centre): stop this far short of what it sees
    stuck_window_s: float = 3.0  # a robot that moved less than stuck_progress_m in this window is stuck
    stuck_progress_m: float = 0.1
    recovery_s: float = 1.0  # back up and turn for this long, then replan
    recovery_speed_mps: float = 0.15
    yield_distance_m: float = 0.7  # a teammate closer than this ahead: the robot with the higher index waits
    max_yield_s: float = 3.0  # then it counts as blocked and recovers

    def __post_init__(self):
        for name in ("rate_hz", "lookahead_min_m", "lookahead_gain_s", "lookahead_max_m", "turn_in_place_rad",
                     "goal_tolerance_m", "max_lateral_accel_mps2", "min_turn_speed_mps", "stop_distance_m",
                     "stuck_window_s", "stuck_progress_m", "recovery_s",
                     "recovery_speed_mps", "yield_distance_m", "max_yield_s"):
            value = getattr(self, name)
            need(isinstance(value, int | float) and not isinstance(value, bool) and 0 < value < math.inf,
                 f"control.{name}", "a finite number > 0", value)
        need(self.lookahead_min_m <= self.lookahead_max_m, "control.lookahead_max_m",
             f">= lookahead_min_m ({self.lookahead_min_m})", self.lookahead_max_m)


def wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


class PurePursuit:
    """One robot's tracking controller. ``command(pose, path)`` -> (v, w), the commanded forward speed and
    yaw rate for the next control period, never changing by more than the acceleration limits allow."""

    def __init__(self, robot: RobotConfig, control: ControlConfig):
        self.robot, self.control = robot, control
        self.dt = 1.0 / control.rate_hz
        self.v = 0.0
        self.w = 0.0

    def reset(self) -> None:
        self.v = self.w = 0.0

    def _ramp(self, v_target: float, w_target: float) -> tuple[float, float]:
        r = self.robot
        dv = r.max_accel_mps2 * self.dt
        dw = r.max_turn_accel_rps2 * self.dt
        self.v += float(np.clip(v_target - self.v, -dv, dv))
        self.w += float(np.clip(w_target - self.w, -dw, dw))
        return self.v, self.w

    def stop(self) -> tuple[float, float]:
        return self._ramp(0.0, 0.0)

    def drive(self, v_target: float, w_target: float) -> tuple[float, float]:
        """Ramp towards a commanded (v, w) within the speed limits (recovery manoeuvres)."""
        r = self.robot
        return self._ramp(float(np.clip(v_target, -r.max_speed_mps, r.max_speed_mps)),
                          float(np.clip(w_target, -r.max_turn_rate_rps, r.max_turn_rate_rps)))

    def command(self, pose, path: np.ndarray, front_clearance_m: float = math.inf) -> tuple[float, float]:
        """``pose`` (x, y, yaw); ``path`` (k, 2) waypoints in metres ending at the goal;
        ``front_clearance_m``: the free distance ahead in the robot's last scan (it slows down so that it
        can stop short of it)."""
        r, c = self.robot, self.control
        x, y, yaw = (float(v) for v in pose[:3])
        d = np.hypot(path[:, 0] - x, path[:, 1] - y)
        nearest = int(np.argmin(d))
        lookahead = float(np.clip(c.lookahead_gain_s * abs(self.v), c.lookahead_min_m, c.lookahead_max_m))
        ahead = np.flatnonzero(d[nearest:] >= lookahead)
        target = path[nearest + ahead[0]] if ahead.size else path[-1]
        alpha = float(wrap(math.atan2(target[1] - y, target[0] - x) - yaw))
        rest = path[nearest:]
        remaining = float(d[nearest] + np.hypot(*np.diff(rest, axis=0).T).sum())
        # Speeds from which the robot can still stop (v^2 = 2 a d, with margin) at the goal and short of
        # what its LiDAR sees ahead.
        brake = 2.0 * 0.8 * r.max_accel_mps2
        v_stop = math.sqrt(brake * max(remaining - 0.5 * c.goal_tolerance_m, 0.0))
        v_stop = min(v_stop, math.sqrt(brake * max(front_clearance_m - c.stop_distance_m, 0.0)))
        if abs(alpha) > c.turn_in_place_rad:
            v_target = 0.0
            w_target = math.copysign(r.max_turn_rate_rps, alpha) * min(1.0, abs(alpha))
        else:
            dist = max(float(np.hypot(target[0] - x, target[1] - y)), 1e-6)
            kappa = 2.0 * math.sin(alpha) / dist  # pure pursuit's arc to the lookahead point
            # Keep the arc: slow down so that the turn rate and the lateral acceleration stay in bounds.
            v_arc = min(r.max_turn_rate_rps, math.sqrt(c.max_lateral_accel_mps2 * abs(kappa))) / max(
                abs(kappa), 1e-9)
            v_target = max(0.0, min(r.max_speed_mps * math.cos(alpha), v_stop, v_arc))
            w_target = kappa * max(v_target, c.min_turn_speed_mps)
            if v_target < 0.05 and abs(alpha) > 0.1:  # held back by what it sees: face the path
                w_target = math.copysign(min(r.max_turn_rate_rps, 2.0 * abs(alpha)), alpha)
            w_target = float(np.clip(w_target, -r.max_turn_rate_rps, r.max_turn_rate_rps))
        return self._ramp(v_target, w_target)


def wheel_speeds(v: float, w: float, robot: RobotConfig) -> tuple[float, float]:
    """(left, right) wheel angular speeds (rad/s) of a differential drive for body speeds (v, w); when a wheel
    would pass the top wheel speed both are scaled down together, so the robot keeps the commanded arc."""
    half = robot.wheel_base_m / 2
    left, right = (v - w * half) / robot.wheel_radius_m, (v + w * half) / robot.wheel_radius_m
    scale = max(abs(left), abs(right)) / robot.max_wheel_speed_rps
    return (left / scale, right / scale) if scale > 1 else (left, right)


class StuckMonitor:
    """Counts a robot as stuck when it has a goal and moved less than ``stuck_progress_m`` over the last
    ``stuck_window_s``; then it backs up and turns away for ``recovery_s`` before it plans again."""

    def __init__(self, control: ControlConfig):
        self.control = control
        self.window = max(1, int(round(control.stuck_window_s * control.rate_hz)))
        self.reset()

    def reset(self) -> None:
        self.history: list[tuple[float, float]] = []
        self.recovering = 0  # control periods left in the current recovery
        self.turn = 1.0

    def pause(self) -> None:
        """The robot is not trying to move (no goal, waiting): standing still is no sign of being stuck."""
        self.history.clear()

    def update(self, pose) -> bool:
        """Record the pose; True when the robot just became stuck (a new stuck event)."""
        self.history.append((float(pose[0]), float(pose[1])))
        if len(self.history) > self.window:
            self.history.pop(0)
        if self.recovering or len(self.history) < self.window:
            return False
        (x0, y0), (x1, y1) = self.history[0], self.history[-1]
        if math.hypot(x1 - x0, y1 - y0) >= self.control.stuck_progress_m:
            return False
        self.start_recovery()
        return True

    def start_recovery(self) -> None:
        self.recovering = max(1, int(round(self.control.recovery_s * self.control.rate_hz)))
        self.turn = -self.turn  # alternate the side each time
        self.history.clear()

    def recovery_command(self) -> tuple[float, float]:
        """(v, w) to drive during a recovery period (back up while turning)."""
        self.recovering -= 1
        return -self.control.recovery_speed_mps, 1.5 * self.turn
