"""Planning-based exploration (Matignon, Jeanpierre & Mouaddib, AAAI 2012): a Dec-MDP solved
online with distributed value functions, predicting teammates that are out of range."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tbde.methods.base import Method
from tbde.world.information_gain import information_gain
from tbde.world.teammates import (
    PlannerCache,
    Teammate,
    distance_to_points,
    distance_to_polyline,
    finite_or,
    linear_overlap,
    target_rc,
    teammates,
)
from tbde.world.world import RobotView

PREDICTIONS = ("line", "path")


@dataclass(frozen=True)
class Prediction:
    """Where the deciding robot believes a teammate is now, and what it is doing.

    position: (row, col) in cells (float); route: (m, 2) cells from the last communicated cell
    to `position` (what it has driven, and so scanned, since); goal: (2,) or None;
    eta_s: seconds from the last message to reaching the goal; commitment: probability that it
    is still heading for, or sitting at, `goal` (1 until the eta, then exp(-(age - eta) / stay_s)).
    """

    position: np.ndarray
    route: np.ndarray
    goal: np.ndarray | None
    eta_s: float
    commitment: float


def _along(route: np.ndarray, arc: float) -> tuple[np.ndarray, np.ndarray]:
    """The point at arc length `arc` (cells) along a polyline, and the polyline up to it."""
    if len(route) < 2:
        return route[0].astype(np.float64), route[:1].astype(np.float64)
    seg = np.hypot(*np.diff(route, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if arc >= cum[-1]:
        return route[-1].astype(np.float64), route.astype(np.float64)
    k = int(np.searchsorted(cum, arc, side="right")) - 1
    frac = (arc - cum[k]) / seg[k] if seg[k] > 0 else 0.0
    point = route[k] + frac * (route[k + 1] - route[k])
    return point, np.vstack([route[: k + 1], point]).astype(np.float64)


def predict_teammate(view: RobotView, mate: Teammate, stay_s: float = 10.0, mode: str = "line",
                     planners: PlannerCache | None = None) -> Prediction:
    """Predict a teammate's state from its last message and the time since (Matignon et al.'s
    use of the last communicated state and the elapsed time).

    It drives toward its last goal at `view.config.speed_mps` — along the straight line
    (`mode="line"`) or along the shortest path on the deciding robot's own map (`mode="path"`,
    the line where the goal is not reachable there) — and once there sits at the goal: the
    commitment to that goal then decays as exp(-(age - eta) / stay_s), since it has chosen a new
    goal the robot cannot know. A teammate out of contact heard without a goal sits where it was
    heard, with commitment exp(-age / stay_s). A teammate in contact is where it is heard,
    committed to its goal if it has one; without one it is choosing later in this round (it will
    see this robot's choice), commitment 0.
    """
    if mode not in PREDICTIONS:
        raise ValueError(f"mode must be one of {PREDICTIONS}, got {mode!r}")
    cell = mate.cell.astype(np.float64)
    if mate.goal is None:
        # In contact without a goal: it chooses later in this round and will see this robot's
        # choice, so it claims nothing. Out of contact: it was last seen without a goal.
        commitment = 0.0 if mate.in_contact else math.exp(-mate.age_s / stay_s)
        return Prediction(cell, cell[None, :], None, 0.0, commitment)
    goal = mate.goal.astype(np.float64)
    if mate.in_contact:
        return Prediction(cell, cell[None, :], mate.goal, 0.0, 1.0)
    route = np.stack([cell, goal])
    if mode == "path" and planners is not None:
        w = view.local_map.shape[1]
        flat_goal = int(mate.goal[0]) * w + int(mate.goal[1])
        paths = planners.paths_from(view, mate.cell)
        if paths.traversable.flat[flat_goal] and paths.reachable.flat[flat_goal]:
            p = paths.path_to(flat_goal)
            route = np.stack([p // w, p % w], axis=1).astype(np.float64)
    length = float(np.hypot(*np.diff(route, axis=0).T).sum()) if len(route) > 1 else 0.0
    step = view.config.speed_mps / view.resolution  # cells per second
    position, travelled = _along(route, step * mate.age_s)
    eta = length / step
    commitment = 1.0 if mate.age_s <= eta else math.exp(-(mate.age_s - eta) / stay_s)
    return Prediction(position, travelled, mate.goal, eta, commitment)


class PlanningBased(Method):
    """Distributed value functions (DVF) for the exploration Dec-MDP, solved online per decision.

    Matignon et al. decouple the Dec-MDP into one MDP per robot plus an interaction layer:

        V_i(s) = max_a [ R(s, a)
                         + gamma * sum_s' T(s, a, s') (V_i(s') - sum_{j != i} f_ij Pr(s' | s_j) V_j(s')) ]

    where Pr(s' | s_j) is the probability that teammate j is in (or heads for) s', computed from
    j's last communicated state and the elapsed time while j is out of range. Here a state is a
    robot's cell, an action is "go to frontier target t" (a macro-action; the world plans the
    path), and one decision evaluates each action once (a one-step look-ahead over targets):

        Q_i(t) = gamma ** tau(t) * G(t) * (1 - f * P(t)) - c * tau(t)
        P(t)   = 1 - prod_j (1 - P_j(t))
        P_j(t) = max( rho_j * K(||t - g_j||),  K(dist(t, route_j)) ),   K(d) = max(0, 1 - d / R)

    * G(t): reward, m^2 of unknown space visible from t on the robot's map (`information_gain`).
    * tau(t): travel time, path length / speed (s); c: cost per second (m^2/s; the world's
      reward counts 1 per m^2 new and -1 per second); gamma: discount per second.
    * P_j(t): probability that teammate j scans t's area: it heads for (or sits at) its goal g_j
      with probability rho_j (`predict_teammate`), and an out-of-range teammate has already driven
      route_j since it was last heard (area the robot's map cannot show). V_j(t) ~ G(t): what
      j would gain there is what i would lose; f = `interaction` is f_ij.
    * Teammates in contact: their goal chosen in this round (`fresh`) or followed now; a
      teammate in contact still choosing in this round will see this robot's choice.

    Simplifications of the full Dec-MDP (stated, since the paper's model is richer): no value
    iteration over a grid of states (one look-ahead over the frontier targets, whose paths are
    exact shortest paths); V_j is approximated by the gain of the area instead of j's own value
    function computed by empathy; Pr(s' | s_j) is the deterministic motion toward the last goal
    (line or path) with an exponential decay after arrival, instead of j's stochastic policy;
    the local coordination of close interactions (robots meeting in a corridor) is left out
    (the world ignores robot-robot collisions). Defaults: gamma = 0.9 / s and c = 4 m^2/s (chosen
    on random maps, since the paper gives none for this setting; measured: docs/results.md),
    f = 1, R = LiDAR range, stay_s = 10 s.

    Reference: L. Matignon, L. Jeanpierre, A.-I. Mouaddib, "Coordinated multi-robot exploration
    under communication constraints using decentralized Markov decision processes", AAAI 2012
    (DVF "decoupling the multi-agent problem into a set of individual agent problems", extended
    to "communication breaks"). The DVF equation above is restated from the DVF literature
    (Schneider et al., ICML 1999, as adapted by Matignon et al.), not checked against the paper's
    equations, which were not available.
    """

    name = "planning_based"

    def __init__(self, gamma: float = 0.9, cost_per_s: float = 4.0, interaction: float = 1.0,
                 radius_m: float | None = None, stay_s: float = 10.0, predict: str = "line",
                 gain_coarse: int = 2):
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
        if not (cost_per_s >= 0 and math.isfinite(cost_per_s)):
            raise ValueError(f"cost_per_s must be a finite number >= 0, got {cost_per_s!r}")
        if not 0 <= interaction <= 1:
            raise ValueError(f"interaction must be in [0, 1], got {interaction!r}")
        if radius_m is not None and not radius_m > 0:
            raise ValueError(f"radius_m must be > 0, got {radius_m!r}")
        if not stay_s > 0:
            raise ValueError(f"stay_s must be > 0, got {stay_s!r}")
        if predict not in PREDICTIONS:
            raise ValueError(f"predict must be one of {PREDICTIONS}, got {predict!r}")
        self.gamma = float(gamma)
        self.cost_per_s = float(cost_per_s)
        self.interaction = float(interaction)
        self.radius_m = radius_m
        self.stay_s = float(stay_s)
        self.predict = predict
        self.gain_coarse = int(gain_coarse)
        self._planners = PlannerCache()

    def predictions(self, view: RobotView, fresh: dict[int, int]) -> dict[int, Prediction]:
        """The predicted state of every teammate the robot has heard from."""
        return {m.index: predict_teammate(view, m, self.stay_s, self.predict, self._planners)
                for m in teammates(view, fresh)}

    def interaction_probability(self, view: RobotView, fresh: dict[int, int]) -> np.ndarray:
        """P(t) for every target: probability that some teammate scans its area."""
        res = view.resolution
        radius = self.radius_m if self.radius_m is not None else view.config.sensor_range_m
        rc = target_rc(view)
        free = np.ones(len(rc))
        for pred in self.predictions(view, fresh).values():
            # Heading for (or sitting at) its goal; without a goal, staying around where it is.
            anchor = pred.goal if pred.goal is not None else pred.position
            d_m = distance_to_points(rc, np.asarray(anchor, dtype=np.float64)[None, :])[:, 0] * res
            p = pred.commitment * linear_overlap(d_m, radius)
            if len(pred.route) > 1:
                p = np.maximum(p, linear_overlap(distance_to_polyline(rc, pred.route) * res, radius))
            free *= 1.0 - p
        return 1.0 - free

    def values(self, view: RobotView, fresh: dict[int, int]) -> np.ndarray:
        """Q_i(t) for every target (see the class docstring)."""
        gain = information_gain(view, coarse=self.gain_coarse)
        tau = finite_or(view.targets.distances, 1e9) * view.resolution / view.config.speed_mps
        loss = self.interaction * self.interaction_probability(view, fresh)
        return self.gamma**tau * gain * (1.0 - loss) - self.cost_per_s * tau

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        return int(view.targets.cells[int(np.argmax(self.values(view, fresh)))])
