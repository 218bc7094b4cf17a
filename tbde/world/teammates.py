"""What the coordinated methods share: geometry of targets, teammate beliefs, claimed clusters.

Everything here reads only a `RobotView` (and the `fresh` goals of the same round): the deciding
robot's own map, its targets and the last communicated state of its teammates. Nothing touches
the world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tbde.world.shortest_paths import PathsFrom, Planner
from tbde.world.world import RobotView


# --------------------------------------------------------------------- geometry
def target_rc(view: RobotView) -> np.ndarray:
    """float64 (k, 2): (row, col) of each target."""
    w = view.local_map.shape[1]
    cells = view.targets.cells
    return np.stack([cells // w, cells % w], axis=1).astype(np.float64)


def linear_overlap(distance_m: np.ndarray, radius_m: float) -> np.ndarray:
    """P(d) = max(0, 1 - d / radius): the linear fall-off of sensor overlap with distance."""
    if radius_m <= 0:
        return np.zeros_like(distance_m, dtype=np.float64)
    return np.clip(1.0 - np.asarray(distance_m, dtype=np.float64) / radius_m, 0.0, 1.0)


def distance_to_points(rc: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(k, m) Euclidean distances (cells) from target (row, col)s to points (m, 2)."""
    d = rc[:, None, :] - np.asarray(points, dtype=np.float64)[None, :, :]
    return np.hypot(d[..., 0], d[..., 1])


def distance_to_polyline(rc: np.ndarray, route: np.ndarray) -> np.ndarray:
    """(k,) Euclidean distances (cells) from points to a polyline (m, 2), all segments at once."""
    route = np.asarray(route, dtype=np.float64)
    if len(route) == 1:
        return distance_to_points(rc, route)[:, 0]
    a = route[:-1]  # (s, 2)
    ab = route[1:] - a
    denom = np.maximum((ab * ab).sum(axis=1), 1e-12)
    ap = rc[:, None, :] - a[None, :, :]  # (k, s, 2)
    s = np.clip((ap * ab[None]).sum(axis=2) / denom[None], 0.0, 1.0)
    d = ap - s[..., None] * ab[None]
    return np.hypot(d[..., 0], d[..., 1]).min(axis=1)


# ------------------------------------------------------------------ teammates
@dataclass(frozen=True)
class Teammate:
    """What the deciding robot believes about one teammate."""

    index: int
    cell: np.ndarray  # int64 (2,): last communicated cell (exact now when in contact)
    goal: np.ndarray | None  # int64 (2,): its goal as the robot believes it, None if unknown / none
    age_s: float  # seconds since it was heard (0: in contact now)
    in_contact: bool
    fresh: bool  # it chose `goal` earlier in this same decision round


def goal_is_open(view: RobotView, goal_rc) -> bool:
    """True while the robot's own map shows frontier cells in the 3x3 block around `goal_rc`.

    For a teammate in contact (same network, same map) this is exactly the world's test of a live
    goal: a teammate whose goal is no longer open has reached or lost it and is choosing again.
    """
    labels = view.targets.labels
    r, c = int(goal_rc[0]), int(goal_rc[1])
    h, w = labels.shape
    if not (0 <= r < h and 0 <= c < w):
        return False
    return bool(labels[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2].any())


def teammates(view: RobotView, fresh: dict[int, int]) -> list[Teammate]:
    """The robot's beliefs about every teammate it has heard from (itself excluded).

    Goal: the fresh goal of this round if there is one; for a teammate in contact, its heard goal
    while that is still open in the (shared) map, else None (it is choosing in this round too);
    for a teammate out of contact, the goal it had when last heard (None if it had none).
    """
    w = view.local_map.shape[1]
    out = []
    for j in range(view.n_robots):
        if j == view.robot or not np.isfinite(view.teammate_age_s[j]) or view.teammate_cell[j, 0] < 0:
            continue
        age = float(view.teammate_age_s[j])
        in_contact = age == 0.0
        goal = None
        is_fresh = j in fresh and in_contact
        if is_fresh:
            goal = np.array(divmod(int(fresh[j]), w), dtype=np.int64)
        elif view.teammate_goal[j, 0] >= 0:
            heard = view.teammate_goal[j].astype(np.int64)
            if not in_contact or goal_is_open(view, heard):
                goal = heard
        out.append(Teammate(j, view.teammate_cell[j].astype(np.int64), goal, age, in_contact, is_fresh))
    return out


def claimed_targets(view: RobotView, goals: list[np.ndarray]) -> np.ndarray:
    """bool (k,): targets whose frontier cluster one of `goals` (row, col) is on or next to, or
    that are the goal cell itself. A target stands for its whole cluster, and a cluster's target
    moves as the cluster shrinks, so a claim is matched by cluster, not only by cell."""
    t = view.targets
    claimed = np.zeros(len(t), dtype=bool)
    if not goals:
        return claimed
    labels = t.labels
    h, w = labels.shape
    ids = set()
    cells = set()
    for g in goals:
        r, c = int(g[0]), int(g[1])
        cells.add(r * w + c)
        block = labels[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        ids.update(int(x) for x in np.unique(block) if x)
    if ids:
        claimed |= np.isin(t.cluster_ids, np.fromiter(ids, dtype=np.int64))
    claimed |= np.isin(t.cells, np.fromiter(cells, dtype=np.int64))
    return claimed


def available_targets(view: RobotView, held: list[np.ndarray], fresh_held: list[np.ndarray] | None = None
                      ) -> np.ndarray:
    """bool (k,): the targets left to the deciding robot when teammates hold the goals `held`
    ((row, col) each), of which `fresh_held` were chosen in this very round.

    The first of these that leaves a target: every held cluster out (`claimed_targets`); every
    held cell out; the clusters chosen in this round out; the cells chosen in this round out;
    nothing out (more robots than targets). So robots deciding in one round never share a
    target while there are more targets than goals chosen in the round.
    """
    fresh_held = [] if fresh_held is None else fresh_held
    w = view.local_map.shape[1]
    cells = view.targets.cells

    def cells_of(goals):
        return ~np.isin(cells, np.array([int(g[0]) * w + int(g[1]) for g in goals], dtype=np.int64))

    for goals in (held, fresh_held):
        if not goals:
            continue
        for free in (~claimed_targets(view, goals), cells_of(goals)):
            if free.any():
                return free
    return np.ones(len(cells), dtype=bool)


# --------------------------------------------------------------------- planning
class PlannerCache:
    """One `Planner` (scratch buffers) per map shape, owned by a method: searches a method runs
    for teammates never share the world's planner or its timings."""

    def __init__(self):
        self._planners: dict[tuple[int, int], Planner] = {}

    def paths_from(self, view: RobotView, cell_rc) -> PathsFrom:
        """Shortest paths from `cell_rc` over the deciding robot's own traversable map."""
        shape = view.local_map.shape
        planner = self._planners.get(shape)
        if planner is None:
            planner = self._planners[shape] = Planner(shape)
        source = int(cell_rc[0]) * shape[1] + int(cell_rc[1])
        return PathsFrom(planner, view.targets.paths.traversable, source)


def finite_or(values: np.ndarray, fill: float) -> np.ndarray:
    """Replace inf (unreachable) by `fill`."""
    return np.where(np.isfinite(values), values, fill)
