"""A robot's frontier targets as tokens: a fixed-width feature row per candidate goal.

Everything comes from the deciding robot's `RobotView` (its own map, its targets, what it last
heard from each teammate) and the goals that teammates in contact claimed earlier in the same
round (``fresh``): nothing a robot could not know. Lengths are in metres / 10, so the features
mean the same on any map size and resolution; nothing depends on the team size (teammates are
summarised by minima and fractions).
"""

from __future__ import annotations

import numpy as np

from tbde.world.information_gain import information_gain
from tbde.world.teammates import PlannerCache, claimed_targets, teammates
from tbde.world.world import RobotView

#: Feature columns of a candidate token, in order.
FEATURES = (
    "path_m",  # shortest path from the robot (m / 10)
    "euclid_m",  # straight-line distance from the robot (m / 10)
    "dx_m",  # column offset from the robot (m / 10)
    "dy_m",  # row offset from the robot (m / 10)
    "cluster",  # log1p(frontier cells in the target's cluster) / 5
    "gain",  # unknown area a scan from the target would see, over the LiDAR disk's area
    "mate_path_m",  # shortest path to it from the nearest heard teammate's last cell (m / 10; CAP: none)
    "mates_closer",  # fraction of heard teammates with a shorter path to it than the robot's
    "claim_m",  # distance to the nearest goal a teammate holds or just claimed (m / 10; CAP: none)
    "claimed",  # 1 if a teammate's goal is on the target's cluster
    "claim_age",  # age of that nearest claim's message (s / 30; 0: in contact now)
    "valid",  # 1 for a real candidate (0 in padding rows)
)
N_FEATURES = len(FEATURES)
#: Features that stand for "no such teammate" or "farther than this" (100 m).
CAP = 10.0


class CandidateBuilder:
    """``tokens(view, fresh, k)`` -> (features float32 (k, F), cells int64 (k,), mask bool (k,)).

    Keeps the ``k`` targets with the shortest paths (ties: lower cell index); padding rows are
    zeros with cell -1. Owns its planner buffers (one per map shape) for the teammates' searches.
    """

    def __init__(self, gain: bool = True):
        self.gain = bool(gain)
        self._planners = PlannerCache()

    def tokens(self, view: RobotView, fresh: dict[int, int], k: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = view.targets
        w = view.local_map.shape[1]
        scale = view.resolution / 10.0  # cells -> m / 10
        feats = np.zeros((k, N_FEATURES), dtype=np.float32)
        cells = np.full(k, -1, dtype=np.int64)
        mask = np.zeros(k, dtype=bool)
        if len(t) == 0:
            return feats, cells, mask
        own = t.distances
        keep = np.lexsort((t.cells, own))[:k]
        m = keep.size
        tc = t.cells[keep]
        rc = np.stack([tc // w, tc % w], axis=1).astype(np.float64)
        r0, c0 = view.cell
        d_own = own[keep]
        feats[:m, 0] = np.minimum(d_own * scale, CAP)
        feats[:m, 1] = np.minimum(np.hypot(rc[:, 0] - r0, rc[:, 1] - c0) * scale, CAP)
        feats[:m, 2] = np.clip((rc[:, 1] - c0) * scale, -CAP, CAP)
        feats[:m, 3] = np.clip((rc[:, 0] - r0) * scale, -CAP, CAP)
        feats[:m, 4] = np.log1p(t.cluster_sizes[keep]) / 5.0
        if self.gain:
            disk = np.pi * view.config.sensor_range_m**2
            feats[:m, 5] = information_gain(view)[keep] / disk
        mates = teammates(view, fresh)
        mate_d = [self._planners.paths_from(view, mate.cell).distances(tc) for mate in mates
                  if view.targets.paths.traversable[int(mate.cell[0]), int(mate.cell[1])]]
        if mate_d:
            d = np.stack(mate_d)
            feats[:m, 6] = np.minimum(np.min(d, axis=0) * scale, CAP)
            feats[:m, 7] = (d < d_own[None, :]).sum(axis=0) / len(mates)
        else:
            feats[:m, 6] = CAP
        goals = [mate for mate in mates if mate.goal is not None]
        if goals:
            g = np.stack([mate.goal for mate in goals]).astype(np.float64)
            dist = np.hypot(rc[:, None, 0] - g[None, :, 0], rc[:, None, 1] - g[None, :, 1])
            nearest = np.argmin(dist, axis=1)
            feats[:m, 8] = np.minimum(dist[np.arange(m), nearest] * scale, CAP)
            feats[:m, 9] = claimed_targets(view, [mate.goal for mate in goals])[keep]
            ages = np.array([mate.age_s for mate in goals])
            feats[:m, 10] = np.minimum(ages[nearest] / 30.0, CAP)
        else:
            feats[:m, 8] = CAP
        feats[:m, 11] = 1.0
        cells[:m] = tc
        mask[:m] = True
        return feats, cells, mask
