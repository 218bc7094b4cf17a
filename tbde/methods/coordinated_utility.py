"""Coordinated exploration (Burgard, Moors, Stachniss & Schneider, IEEE T-RO 2005)."""

from __future__ import annotations

import math

import numpy as np

from tbde.methods.base import Method
from tbde.world.teammates import (
    available_targets,
    distance_to_points,
    finite_or,
    linear_overlap,
    target_rc,
    teammates,
)
from tbde.world.world import RobotView

DISCOUNTS = ("subtract", "multiply")


class CoordinatedUtility(Method):
    """Targets carry a utility that falls near targets already taken by teammates in contact.

    Burgard et al.'s Algorithm 1: every target starts with U(t) = 1; each time a target t' is
    assigned, the utility of every target t in its visibility area is reduced,

        U(t) <- U(t) - P(||t - t'||)      (the paper's rule, `discount="subtract"`), or
        U(t) <- U(t) * (1 - P(||t - t'||))                    (`discount="multiply"`),

    with P(d) the probability that the sensor covers a point at distance d from t'; here the
    linear fall-off P(d) = max(0, 1 - d / max_range), max_range = the LiDAR range by default.
    The robot then picks argmax_t U(t) - beta * V(t), V(t) its path length to t divided by its
    longest path length to a target (costs normalised to [0, 1]; beta trades cost for utility).

    Decentralised and in turn (the paper's limited-communication variant coordinates each
    sub-team of robots that can talk): the assigned targets t' are the goals chosen earlier in
    this round by teammates in contact (`fresh`) and the goals teammates in contact are
    following now (heard with age 0, still frontiers in the shared map). Teammates out of
    contact are ignored, as in the paper. Each target goes to one robot: targets held by
    teammates in contact are not taken while others are left, and with more robots than targets
    a target chosen in this same round is the last to be shared (`common.available_targets`).
    Euclidean distances between targets, as in the paper's ||t - t'||.

    Reference: W. Burgard, M. Moors, C. Stachniss, F. Schneider, "Coordinated multi-robot
    exploration", IEEE Transactions on Robotics 21(3), 2005. The search tool found the paper's
    abstract ("whenever a target point is assigned to a specific robot, the utility of the
    unexplored area visible from this target position is reduced") but not its equations; the
    update rule and the trade-off U - beta * V are restated from the paper's Algorithm 1, and
    the linear P(d) stands for the paper's sensor-model-derived P. Defaults: beta = 1.
    """

    name = "coordinated_utility"

    def __init__(self, beta: float = 1.0, max_range_m: float | None = None, discount: str = "subtract"):
        if not (beta >= 0 and math.isfinite(beta)):
            raise ValueError(f"beta must be a finite number >= 0, got {beta!r}")
        if max_range_m is not None and not max_range_m > 0:
            raise ValueError(f"max_range_m must be > 0, got {max_range_m!r}")
        if discount not in DISCOUNTS:
            raise ValueError(f"discount must be one of {DISCOUNTS}, got {discount!r}")
        self.beta = float(beta)
        self.max_range_m = max_range_m
        self.discount = discount

    def scores(self, view: RobotView, fresh: dict[int, int]) -> np.ndarray:
        """U(t) - beta * V(t) for every target; -inf on targets already taken (while others are left:
        `common.available_targets`)."""
        mates = [m for m in teammates(view, fresh) if m.in_contact and m.goal is not None]
        claims = [m.goal for m in mates]
        utility = np.ones(len(view.targets))
        if claims:
            radius = self.max_range_m if self.max_range_m is not None else view.config.sensor_range_m
            d_m = distance_to_points(target_rc(view), np.array(claims)) * view.resolution
            p = linear_overlap(d_m, radius)
            if self.discount == "subtract":
                utility -= p.sum(axis=1)
            else:
                utility *= (1.0 - p).prod(axis=1)
        dist = finite_or(view.targets.distances, np.nan)
        longest = np.nanmax(dist) if np.isfinite(dist).any() else 1.0
        cost = np.nan_to_num(dist / max(longest, 1e-9), nan=1e9)
        score = utility - self.beta * cost
        score[~available_targets(view, claims, [m.goal for m in mates if m.fresh])] = -np.inf
        return score

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        return int(view.targets.cells[int(np.argmax(self.scores(view, fresh)))])
