"""Classical methods: complete episodes, reproducibility, decentralization, coordination, registry."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from tbde.methods import (
    CLASSICAL_METHODS,
    METHODS,
    Assignment,
    CoordinatedUtility,
    Method,
    NearestFrontier,
    NextBestView,
    PlanningBased,
    RandomFrontier,
    make_method,
    predict_teammate,
)
from tbde.methods.episode import run_episode
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.config import WorldConfig
from tbde.world.frontiers import FrontierTargets
from tbde.world.information_gain import information_gain
from tbde.world.lidar import flat_rays, scan_into
from tbde.world.maps import random_map
from tbde.world.teammates import PlannerCache, Teammate, teammates
from tbde.world.world import ExplorationWorld, RobotView

NAMES = sorted(CLASSICAL_METHODS)
COORDINATED = ["next_best_view", "planning_based", "coordinated_utility", "assignment"]


@pytest.fixture
def world_config(small_world):
    """``world_config(**overrides)``: the small world of conftest.py (120 x 120 maps, 12 m: a 4 m LiDAR
    leaves something to explore; 5-cell clusters still count), the team placed anywhere."""
    return functools.partial(small_world, start_spread_m=None)


class Checked(Method):
    """Wraps a method: every choice must be one of the view's targets."""

    def __init__(self, inner: Method):
        self.inner = inner
        self.name = inner.name
        self.calls = 0

    def reset(self, n_robots: int) -> None:
        self.inner.reset(n_robots)

    def choose(self, view: RobotView, fresh: dict[int, int]) -> int:
        goal = self.inner.choose(view, fresh)
        assert isinstance(goal, int)
        assert goal in set(view.targets.cells.tolist()), (self.name, goal)
        self.calls += 1
        return goal


def decisions(world: ExplorationWorld, method: Method, max_steps: int = 400):
    """Run an episode with `method`, yielding (view, fresh, choice) at every decision."""
    world.reset()
    method.reset(world.n)
    for _ in range(max_steps):
        if world.done:
            return
        chosen = {}
        for robot in world.asking:
            view = world.view(robot)
            fresh = {j: g for j, g in chosen.items() if view.in_contact[j]}
            chosen[robot] = int(method.choose(view, fresh))
            yield view, fresh, chosen[robot]
        world.step(chosen)


# ---------------------------------------------------------------- episodes
@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_every_method_completes_episodes(name, world_config, small_map):
    for n_robots in (2, 3, 4):
        for comm in (5.0, 8.0):
            for seed in (0, 1):
                config = world_config(n_robots=n_robots, comm_range_m=comm)
                world = ExplorationWorld(small_map(seed), config, seed=seed + 10 * n_robots)
                method = Checked(make_method(name))
                m = run_episode(world, method)
                assert m.completed and not m.truncated, (name, n_robots, comm, seed, m.summary())
                assert m.coverage >= 0.99, (name, n_robots, comm, seed, m.summary())
                assert method.calls == m.decisions


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_every_method_completes_a_paper_sized_episode(name):
    world = ExplorationWorld(random_map(3), WorldConfig(n_robots=2, comm_range_m=5.0), seed=3)
    m = run_episode(world, Checked(make_method(name)))
    assert m.completed and m.coverage >= 0.99, (name, m.summary())


@pytest.mark.parametrize("name,params", [
    ("planning_based", {"predict": "path"}),
    ("next_best_view", {"gain_coarse": 1}),
    ("coordinated_utility", {"discount": "multiply"}),
    ("assignment", {"utility": "cluster"}),
])
def test_method_variants_complete_episodes(name, params, world_config, small_map):
    for seed in (0, 1):
        config = world_config(n_robots=3, comm_range_m=5.0)
        m = run_episode(ExplorationWorld(small_map(seed), config, seed=seed),
                        Checked(make_method(name, **params)))
        # Completed: the world found no reachable frontier cluster of min_frontier_size cells
        # left. What is left on a 12 m map with a 4 m LiDAR (pockets whose frontier clusters are
        # under 10 cells or out of the robots' clearance) can pass 1 % on some starts, whatever
        # the method (seen: 1.0-1.2 % here, no dead cells).
        assert m.completed and m.coverage >= 0.98, (name, params, m.summary())


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_metrics(name, world_config, small_map):
    grid = small_map(4)
    config = world_config(n_robots=3, comm_range_m=5.0)
    method = make_method(name)
    runs = []
    for new in (False, False, True):  # the same instance twice (reset clears it), then a new one
        m = run_episode(ExplorationWorld(grid, config, seed=5), make_method(name) if new else method)
        runs.append((m.summary(), m.progress_coverage))
    for summary, progress in runs[1:]:
        assert summary == runs[0][0]
        assert np.array_equal(progress, runs[0][1])


def test_random_frontier_seeds(world_config, small_map):
    grid = small_map(2)
    config = world_config(n_robots=2)
    a = run_episode(ExplorationWorld(grid, config, seed=1), RandomFrontier(seed=1)).summary()
    b = run_episode(ExplorationWorld(grid, config, seed=1), RandomFrontier(seed=2)).summary()
    assert a != b
    with pytest.raises(ValueError, match="seed"):
        RandomFrontier(seed=-1)


# ------------------------------------------------------------ decentralization
def scramble_teammates(world: ExplorationWorld, robot: int, rng: np.random.Generator) -> None:
    """Change everything about the teammates' true state: where they are, their paths, goals,
    maps, what anyone heard, and the server's map. The deciding robot's own map is untouched."""
    free = np.flatnonzero(world.grid.occupied.ravel() == 0)
    for j in range(world.n):
        if j == robot:
            continue
        cell = int(rng.choice(free))
        world._path[j, :2] = cell
        world._path_len[j] = 1
        world._path_idx[j] = 0
        world._seg_prog[j] = 0.0
        world._goal[j] = int(rng.choice(free))
        world._maps[j][:] = FREE
    world._heard_cell[:] = int(rng.choice(free))
    world._heard_goal[:] = int(rng.choice(free))
    world._heard_tick[:] = 0
    world._global[:] = OBSTACLE


STATE = ("_path", "_path_len", "_path_idx", "_seg_prog", "_goal", "_maps", "_heard_cell", "_heard_goal",
         "_heard_tick", "_global")


@pytest.mark.parametrize("name", NAMES)
def test_choice_depends_only_on_the_robot_view(name, world_config, small_map):
    """Scrambling the teammates' true state in the world leaves a choice from the same view alone;
    changing only the view's teammate information changes it (for the coordinated methods)."""
    rng = np.random.default_rng(0)
    method = make_method(name)
    config = world_config(n_robots=3, comm_range_m=5.0)
    world = ExplorationWorld(small_map(6), config, seed=6)
    changed_fresh = changed_heard = checked = 0
    for view, fresh, _ in decisions(world, NearestFrontier()):
        method.reset(world.n)
        before = method.choose(view, fresh)
        saved = {k: getattr(world, k).copy() for k in STATE}
        scramble_teammates(world, view.robot, rng)
        method.reset(world.n)
        assert method.choose(view, fresh) == before, "a choice changed with the world, not the view"
        for k, v in saved.items():
            getattr(world, k)[...] = v
        checked += 1
        if len(view.targets) < 2 or name not in COORDINATED:
            continue
        mate = (view.robot + 1) % view.n_robots  # a teammate, heard from or not
        cell = view.teammate_cell.copy()
        if cell[mate, 0] < 0:
            cell[mate] = view.cell
        age = view.teammate_age_s.copy()
        # A teammate in contact just took this robot's choice (a fresh goal of the same round).
        age[mate] = 0.0
        in_contact = dataclasses.replace(view, teammate_cell=cell, teammate_age_s=age)
        method.reset(world.n)
        after = method.choose(in_contact, {**fresh, mate: before})
        changed_fresh += after != before
        if name in ("coordinated_utility", "assignment"):
            assert after != before, "took the target a teammate in contact just took"
        # A teammate out of contact, heard 1 s ago heading for this robot's choice.
        goal = view.teammate_goal.copy()
        goal[mate] = divmod(before, view.local_map.shape[1])
        age[mate] = 1.0
        heard = dataclasses.replace(view, teammate_cell=cell, teammate_goal=goal, teammate_age_s=age)
        method.reset(world.n)
        changed_heard += method.choose(heard, {k: g for k, g in fresh.items() if k != mate}) != before
    assert checked > 10
    if name in COORDINATED:
        assert changed_fresh > 0, "the teammates' information never mattered"
    if name in ("next_best_view", "planning_based"):
        assert changed_heard > 0, "an out-of-contact teammate's last goal never mattered"


@pytest.mark.parametrize("method_cls", [CoordinatedUtility, Assignment])
@pytest.mark.parametrize("n_robots,comm", [(2, 5.0), (3, math.inf), (4, 8.0)])
def test_robots_in_contact_choose_distinct_targets(method_cls, n_robots, comm, world_config, small_map):
    rounds = 0
    for seed in (0, 1):
        config = world_config(n_robots=n_robots, comm_range_m=comm)
        world = ExplorationWorld(small_map(seed), config, seed=seed)
        for view, fresh, choice in decisions(world, method_cls()):
            if fresh and len(view.targets) > len(set(fresh.values())):
                assert choice not in fresh.values()
                rounds += 1
    assert rounds > 0


# ------------------------------------------------------------- planning based
@pytest.fixture
def first_view(world_config, small_map):
    """``first_view(n_robots, min_targets)``: the first view of an episode start with at least
    `min_targets` targets."""

    def make(n_robots: int = 2, min_targets: int = 2) -> RobotView:
        config = world_config(n_robots=n_robots)
        for seed in range(20):
            world = ExplorationWorld(small_map(seed), config, seed=seed)
            world.reset()
            view = world.view(world.asking[0])
            if len(view.targets) >= min_targets:
                return view
        raise AssertionError("no start with enough targets")

    return make


def test_prediction_of_an_out_of_range_teammate_moves_toward_its_last_goal(first_view):
    view = first_view()
    start, goal = np.array([20, 20]), np.array([20, 60])  # 40 cells = 4 m at 1 m/s: eta 4 s
    mate = Teammate(1, start, goal, 0.0, in_contact=False, fresh=False)
    remaining = []
    for age in (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 20.0):
        p = predict_teammate(view, dataclasses.replace(mate, age_s=age))
        remaining.append(float(np.hypot(*(p.position - goal))))
        assert p.eta_s == pytest.approx(4.0)
        assert p.commitment == (1.0 if age <= 4.0 else pytest.approx(math.exp(-(age - 4.0) / 10.0)))
    assert remaining == pytest.approx([40, 30, 20, 10, 0, 0, 0])
    # Along a path on the robot's own map: the route driven grows and ends at the goal.
    w = view.local_map.shape[1]
    far = int(np.argmax(view.targets.distances))
    goal = np.array(divmod(int(view.targets.cells[far]), w))
    mate = Teammate(1, np.array(view.cell), goal, 0.0, in_contact=False, fresh=False)
    planners = PlannerCache()
    driven = []
    for age in (0.0, 0.5, 1.0, 100.0):
        p = predict_teammate(view, dataclasses.replace(mate, age_s=age), mode="path", planners=planners)
        driven.append(float(np.hypot(*np.diff(p.route, axis=0).T).sum()) if len(p.route) > 1 else 0.0)
    assert driven[0] == 0 and driven[1] == pytest.approx(5.0) and driven[2] == pytest.approx(10.0)
    assert driven[3] == pytest.approx(view.targets.distances[far])
    assert np.array_equal(p.position, goal)


def test_in_contact_teammates_are_where_they_are_heard(first_view):
    view = first_view(n_robots=3)
    for m in teammates(view, {}):
        p = predict_teammate(view, m)
        assert np.array_equal(p.position, m.cell) or not m.in_contact


def test_planning_based_avoids_the_area_a_teammate_heads_for(first_view):
    view = first_view()
    method = PlanningBased()
    best = method.choose(view, {})
    w = view.local_map.shape[1]
    mate = 1 - view.robot
    goal = view.teammate_goal.copy()
    goal[mate] = divmod(best, w)
    cell, age = view.teammate_cell.copy(), view.teammate_age_s.copy()
    cell[mate], age[mate] = view.cell, 0.5
    p = method.interaction_probability(dataclasses.replace(view, teammate_cell=cell, teammate_goal=goal,
                                                           teammate_age_s=age), {})
    assert p[view.targets.cells == best][0] == pytest.approx(1.0)


# ------------------------------------------------------------ information gain
def test_information_gain_matches_the_lidar_exactly_at_full_resolution(world_config, small_map):
    grid = small_map(8)
    world = ExplorationWorld(grid, world_config(n_robots=2), seed=8)
    world.reset()
    for _ in range(5):
        world.step(NearestFrontier().goals(world))
        if world.done:
            break
    view = world.view(world.asking[0])
    known = np.ascontiguousarray(view.local_map)
    gain = information_gain(view, coarse=1)
    rays = flat_rays(view.config.sensor_range_m / view.resolution, known.shape[1])
    truth = (known == OBSTACLE).astype(np.uint8)  # what the robot's map says, unknown see-through
    h, w = known.shape
    for k, cell in enumerate(view.targets.cells):
        seen = np.zeros((1, h, w), dtype=np.uint8)
        scan_into(truth, int(cell) // w, int(cell) % w, rays.reach, rays.rows, rays.cols, rays.nodes,
                  rays.parents, rays.side_a, rays.side_b, rays.cell_of, rays.cells,
                  np.zeros(len(rays.nodes), np.uint8), np.zeros(len(rays.cells), np.uint8), seen,
                  np.zeros(1, np.int64), np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8),
                  np.zeros((h, w), np.int32), 1)
        expected = int(((seen[0] != UNKNOWN) & (known == UNKNOWN)).sum()) * view.resolution**2
        assert gain[k] == pytest.approx(expected)
    coarse = information_gain(view)
    assert np.allclose(coarse, gain, rtol=0.15, atol=0.5)


def test_information_gain_in_the_open_and_behind_a_wall():
    h = w = 61
    known = np.zeros((h, w), dtype=np.uint8)
    known[30, 30] = FREE
    labels = np.zeros((h, w), dtype=np.int32)
    targets = FrontierTargets(cells=np.array([30 * w + 30]), cluster_sizes=np.array([1]),
                              cluster_ids=np.array([1]), labels=labels)
    config = WorldConfig(n_robots=1, sensor_range_m=2.0)
    view = RobotView(0, 0.0, (30, 30), known, targets, np.full((1, 2), -1), np.full((1, 2), -1),
                     np.full(1, np.inf), 0.1, config)
    from tbde.world.lidar import ray_tree

    in_range = ray_tree(20.0).cells.shape[0]
    assert information_gain(view, coarse=1)[0] == pytest.approx((in_range - 1) * 0.01)
    walled = known.copy()
    walled[25, :] = OBSTACLE  # 5 cells above: nothing beyond it is visible
    g = information_gain(dataclasses.replace(view, local_map=walled), coarse=1)[0]
    rr, cc = np.mgrid[:h, :w]
    below = ((rr - 30) ** 2 + (cc - 30) ** 2 <= 400) & (rr > 25)
    assert g == pytest.approx((below.sum() - 1) * 0.01)


# -------------------------------------------------------------------- registry
def test_registry_and_make_method():
    assert set(CLASSICAL_METHODS) == {"nearest_frontier", "next_best_view", "planning_based",
                                      "coordinated_utility", "assignment", "random_frontier"}
    assert set(METHODS) == set(CLASSICAL_METHODS) | {"tbde_net", "dme_drl"}
    for name, cls in CLASSICAL_METHODS.items():
        m = make_method(name)
        assert isinstance(m, cls) and m.name == name
    assert make_method("random_frontier", seed=3).seed == 3
    assert make_method("next_best_view", lam=0.1).lam == 0.1
    assert isinstance(make_method("assignment", utility="cluster"), Assignment)
    assert isinstance(make_method("next_best_view"), NextBestView)


def test_make_method_errors():
    with pytest.raises(ValueError, match="unknown method 'nope'") as err:
        make_method("nope")
    for name in METHODS:
        assert name in str(err.value)
    with pytest.raises(ValueError, match="bad parameters"):
        make_method("next_best_view", bogus=1)
    with pytest.raises(ValueError, match="gamma"):
        make_method("planning_based", gamma=2.0)
    with pytest.raises(ValueError, match="predict"):
        make_method("planning_based", predict="psychic")
    with pytest.raises(ValueError, match="discount"):
        make_method("coordinated_utility", discount="divide")
    with pytest.raises(ValueError, match="utility"):
        make_method("assignment", utility="vibes")
    with pytest.raises(ValueError, match="beta"):
        make_method("coordinated_utility", beta=-1)
