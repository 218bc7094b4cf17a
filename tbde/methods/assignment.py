"""Cost-utility assignment of the robots in contact to targets (Hungarian method)."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from tbde.methods.base import Method
from tbde.world.information_gain import information_gain
from tbde.world.teammates import PlannerCache, available_targets, teammates
from tbde.world.world import RobotView

UTILITIES = ("gain", "cluster")
UNREACHABLE_COST = 1e9


class Assignment(Method):
    """The deciding robot solves a min-cost assignment of the robots it is in contact with to its
    targets, and takes its own assigned target.

        minimise  sum_(r, t) C[r, t] x[r, t],   C[r, t] = L_r(t) - weight * u(t),
        each robot at most one target, each target at most one robot (scipy linear_sum_assignment)

    * Robots: itself and the teammates in contact (heard with age 0) that have no goal yet in
      this round. Teammates in contact that chose earlier in this round (`fresh`) or are following
      a goal that is still a frontier in the shared map keep it: their targets (matched by
      frontier cluster, else by cell) are taken out while another is left
      (`common.available_targets`).
    * L_r(t): shortest-path length (m) from robot r to t on the DECIDING robot's own traversable
      map: its own from `view.targets.distances`, a teammate's from a search from the teammate's
      communicated cell (`PathsFrom` on the same map, with a planner of its own).
    * u(t): `utility="gain"`, the unknown area visible from t (m^2, `information_gain`), or
      `"cluster"`, the frontier length of t's cluster (cells x resolution, m).
    * More robots than targets: the robots left over (the deciding one included) take their
      cheapest target.

    Robots in contact share one map, so they see the same targets and, deciding in turn, hold
    distinct ones. Reference: the optimal-assignment counterpart of the greedy cost-utility rule
    of Burgard et al. (IEEE T-RO 2005), solved by the Hungarian method (H. W. Kuhn, 1955;
    scipy's linear_sum_assignment, a shortest-augmenting-path solver of the same problem).
    Defaults: gain utility, weight = 0.1 m per m^2 (40 m^2 more to see is worth a 4 m detour).
    """

    name = "assignment"

    def __init__(self, utility: str = "gain", weight: float = 0.1, gain_coarse: int = 2):
        if utility not in UTILITIES:
            raise ValueError(f"utility must be one of {UTILITIES}, got {utility!r}")
        if not (weight >= 0 and math.isfinite(weight)):
            raise ValueError(f"weight must be a finite number >= 0, got {weight!r}")
        self.utility = utility
        self.weight = float(weight)
        self.gain_coarse = int(gain_coarse)
        self._planners = PlannerCache()

    def _utility(self, view: RobotView) -> np.ndarray:
        if self.utility == "gain":
            return information_gain(view, coarse=self.gain_coarse)
        return view.targets.cluster_sizes * view.resolution

    def cost_matrix(self, view: RobotView, fresh: dict[int, int]) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """(C, target indices, robots): the rows are the robots still choosing (the deciding one first)."""
        contact = [m for m in teammates(view, fresh) if m.in_contact]
        kept = [m.goal for m in contact if m.goal is not None]
        choosing = [m for m in contact if m.goal is None]
        idx = np.flatnonzero(available_targets(view, kept, [m.goal for m in contact if m.fresh]))
        cells = view.targets.cells[idx]
        res = view.resolution
        rows = [view.targets.distances[idx]]
        for mate in choosing:
            rows.append(self._planners.paths_from(view, mate.cell).distances(cells))
        dist = np.vstack(rows)
        length_m = np.where(np.isfinite(dist), dist * res, UNREACHABLE_COST)
        cost = length_m - self.weight * self._utility(view)[idx][None, :]
        return cost, idx, [view.robot] + [m.index for m in choosing]

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        cost, idx, _ = self.cost_matrix(view, fresh)
        if cost.shape[0] == 1:
            return int(view.targets.cells[idx[int(np.argmin(cost[0]))]])
        robots, targets = linear_sum_assignment(cost)
        mine = targets[robots == 0]
        k = int(mine[0]) if mine.size else int(np.argmin(cost[0]))
        return int(view.targets.cells[idx[k]])
