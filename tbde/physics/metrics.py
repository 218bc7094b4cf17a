"""What a physics episode measures (`PhysicsMetrics`, returned by `PhysicsEpisode.run`)."""

from __future__ import annotations

from dataclasses import dataclass, field

OUTCOMES = ("completed", "exhausted", "truncated")


@dataclass
class PhysicsMetrics:
    outcome: str  # completed / exhausted (no frontier left below the completion rule) / truncated
    time_s: float
    distance_m: float
    coverage: float  # the team's known free cells that are truly free / the true reachable free cells
    map_agreement: float  # the worst robot's share of known cells that match the ground truth
    wall_collisions: int  # contact onsets of a robot body with a wall
    robot_collisions: int  # ... with another robot
    stuck_events: int
    decisions: int
    wall_s: float
    trajectories: list = field(repr=False, default_factory=list)  # per robot (T, 2) x, y
    goals: list = field(repr=False, default_factory=list)  # (time_s, robot, x, y) of every goal given

    @property
    def completed(self) -> bool:
        return self.outcome == "completed"

    def summary(self) -> dict:
        return {"outcome": self.outcome, "time_s": round(self.time_s, 3),
                "distance_m": round(self.distance_m, 3),
                "coverage": round(self.coverage, 5), "map_agreement": round(self.map_agreement, 5),
                "wall_collisions": self.wall_collisions, "robot_collisions": self.robot_collisions,
                "stuck_events": self.stuck_events, "decisions": self.decisions,
                "wall_s": round(self.wall_s, 3),
                "real_time_factor": round(self.time_s / max(self.wall_s, 1e-9), 2)}
