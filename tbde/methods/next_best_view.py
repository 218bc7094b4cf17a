"""Next-Best-View (Colares & Chaimowicz, ACM SAC 2016): information gain, distance, dispersion."""

from __future__ import annotations

import math

import numpy as np

from tbde.methods.base import Method
from tbde.world.information_gain import information_gain
from tbde.world.teammates import distance_to_points, finite_or, linear_overlap, target_rc, teammates
from tbde.world.world import RobotView


class NextBestView(Method):
    """Each robot scores its targets by what it would see there, how far it is, and how close its
    teammates' goals are, and takes the best:

        U(t) = G(t) * exp(-lam * L(t)) * prod_j (1 - w_j * P(||t - g_j||)),   P(d) = max(0, 1 - d / R)

    * G(t): information gain, m^2 of unknown space visible from t within the LiDAR range on the
      robot's own map (`common.information_gain`: the LiDAR's line trie, obstacles opaque, unknown
      see-through; evaluated on 2 x 2 blocks, `gain_coarse`).
    * L(t): shortest-path length from the robot to t on its own map, metres.
    * g_j: where teammate j is heading as the robot knows it: the goal it chose earlier in this
      round (`fresh`), the goal it is following while in contact (heard now, still a frontier), or
      for a teammate out of contact its last communicated goal; a teammate with no known goal
      (in contact and choosing later in this round, or heard without one) counts at its cell.
      w_j = `team_weight` for teammates in contact, `team_weight * exp(-age / team_memory_s)` for
      information `age` seconds old. R = `team_radius_m` (default: the LiDAR range).

    Reference: G. Colares and L. Chaimowicz, "The next frontier: combining information gain and
    distance cost for decentralized multi-robot exploration", ACM SAC 2016. Its exact equation is
    not reproduced (its text was not available): the product G * exp(-lam * L) is the classic
    next-best-view utility of González-Baños & Latombe (IJRR 2002) that it builds on (gain traded
    against path cost), and the factor over teammates is the dispersion term the TBDE-Net paper
    (section 2.1) credits it with ("spreading out the team ... by considering the distance
    information between them"). Defaults: lam = 0.5 / m (a target 2 m farther must offer
    e = 2.7x the area; chosen on random maps, the paper gives no value; measured:
    docs/results.md), R = LiDAR range, team_weight = 0.9.
    """

    name = "next_best_view"

    def __init__(self, lam: float = 0.5, team_weight: float = 0.9, team_radius_m: float | None = None,
                 team_memory_s: float = 30.0, gain_coarse: int = 2):
        if not (lam >= 0 and math.isfinite(lam)):
            raise ValueError(f"lam must be a finite number >= 0, got {lam!r}")
        if not 0 <= team_weight <= 1:
            raise ValueError(f"team_weight must be in [0, 1], got {team_weight!r}")
        if team_radius_m is not None and not team_radius_m > 0:
            raise ValueError(f"team_radius_m must be > 0, got {team_radius_m!r}")
        if not team_memory_s > 0:
            raise ValueError(f"team_memory_s must be > 0, got {team_memory_s!r}")
        self.lam = float(lam)
        self.team_weight = float(team_weight)
        self.team_radius_m = team_radius_m
        self.team_memory_s = float(team_memory_s)
        self.gain_coarse = int(gain_coarse)

    def utilities(self, view: RobotView, fresh: dict[int, int]) -> np.ndarray:
        """U(t) for every target (see the class docstring)."""
        res = view.resolution
        gain = information_gain(view, coarse=self.gain_coarse)
        length_m = finite_or(view.targets.distances, 1e9) * res
        utility = gain * np.exp(-self.lam * length_m)
        radius = self.team_radius_m if self.team_radius_m is not None else view.config.sensor_range_m
        points, weights = [], []
        for mate in teammates(view, fresh):
            points.append(mate.goal if mate.goal is not None else mate.cell)
            weights.append(self.team_weight * math.exp(-mate.age_s / self.team_memory_s))
        if points:
            d_m = distance_to_points(target_rc(view), np.array(points)) * res
            factor = 1.0 - np.array(weights)[None, :] * linear_overlap(d_m, radius)
            utility = utility * factor.prod(axis=1)
        return utility

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        u = self.utilities(view, fresh)
        if not np.any(u > 0):  # no gain anywhere (all targets see no unknown): nearest target
            return int(view.targets.cells[view.targets.nearest()])
        return int(view.targets.cells[int(np.argmax(u))])
