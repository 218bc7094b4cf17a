"""What the world hands out: a step's result, an episode's metrics, one robot's view, and its errors."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tbde.world.config import WorldConfig
from tbde.world.frontiers import FrontierTargets


class PlacementError(ValueError):
    """Robots cannot be placed as asked."""


class GoalError(ValueError):
    """A goal that the world cannot accept."""


OUTCOMES = ("completed", "exhausted", "truncated", "running")


@dataclass(frozen=True)
class StepResult:
    """What one decision step did. Areas in m^2, times in s."""

    reward: float
    new_area_m2: float
    repeat_area_m2: float
    elapsed_s: float
    decisions: int
    completed: bool  # the episode ended with the completion rule met
    terminated: bool  # the episode ended with nothing left to explore (completed or exhausted)
    truncated: bool
    reward_terms: dict = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeMetrics:
    time_s: float
    distance_m: float
    robot_distance_m: tuple[float, ...]
    coverage: float  # explored fraction of the free space the team can reach or see (world/coverage.py)
    decisions: int
    overlap: float  # sum of the robots' own coverages minus 1
    completed: bool  # the completion rule was met
    truncated: bool  # stopped by the time cap or a team that can no longer move
    progress_t: np.ndarray  # s, one entry per tick from 0
    progress_coverage: np.ndarray  # explored fraction at those times
    exhausted: bool = False  # nothing reachable was left to see, but the completion rule is unmet

    @property
    def outcome(self) -> str:
        """One of OUTCOMES: how the episode ended ("running" while it goes on)."""
        if self.completed:
            return "completed"
        if self.exhausted:
            return "exhausted"
        return "truncated" if self.truncated else "running"

    def summary(self) -> dict:
        """The scalar metrics as a plain dict (for printing, CSV rows, logging)."""
        return {
            "time_s": round(self.time_s, 3),
            "distance_m": round(self.distance_m, 3),
            "robot_distance_m": [round(d, 3) for d in self.robot_distance_m],
            "coverage": round(self.coverage, 5),
            "decisions": self.decisions,
            "overlap": round(self.overlap, 5),
            "completed": self.completed,
            "exhausted": self.exhausted,
            "truncated": self.truncated,
            "outcome": self.outcome,
        }


@dataclass(frozen=True)
class RobotView:
    """What one robot knows when it must choose a goal: the only input a method gets.

    Decentralized execution (paper 4.3): its own map, its own cell, its frontier targets, and
    the last communicated cell and goal of each teammate with the age of that message.
    Teammates with age 0 are in contact now (same network).
    """

    robot: int
    time_s: float
    cell: tuple[int, int]
    local_map: np.ndarray  # uint8 (H, W), read-only
    targets: FrontierTargets
    teammate_cell: np.ndarray  # int64 (n, 2), -1 where never heard
    teammate_goal: np.ndarray  # int64 (n, 2), -1 where never heard or no goal
    teammate_age_s: np.ndarray  # float64 (n,), inf where never heard
    resolution: float  # m per cell
    config: WorldConfig

    @property
    def n_robots(self) -> int:
        return self.teammate_cell.shape[0]

    @property
    def in_contact(self) -> np.ndarray:
        """bool (n,): teammates in contact now (itself included)."""
        return self.teammate_age_s == 0.0
