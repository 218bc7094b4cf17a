"""ExplorationWorld: invariants over many episodes, communication, events, rewards, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbde.config import ConfigError
from tbde.methods import NearestFrontier
from tbde.methods.episode import run_episode
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.config import RewardWeights, WorldConfig
from tbde.world.frontiers import frontier_mask
from tbde.world.maps import GridMap, random_map
from tbde.world.world import ExplorationWorld, GoalError, PlacementError


def open_map(h: int = 60, w: int = 60) -> GridMap:
    occ = np.zeros((h, w), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return GridMap(occ, 0.1, "open")


def agrees_with_truth(known: np.ndarray, truth: np.ndarray) -> bool:
    seen = known != UNKNOWN
    return bool(np.all((known[seen] == OBSTACLE) == truth[seen]))


@pytest.mark.parametrize("n_robots,comm", [
    pytest.param(1, 5.0, marks=pytest.mark.slow), (2, 5.0),
    pytest.param(3, math.inf, marks=pytest.mark.slow), (4, 8.0),
])
def test_invariants_over_random_episodes(n_robots, comm, small_map):
    config = WorldConfig(n_robots=n_robots, comm_range_m=comm)
    for seed in range(3):
        grid = small_map(seed)
        world = ExplorationWorld(grid, config, seed=seed)
        world.reset()
        truth = grid.occupied
        known_before = 0
        steps = 0
        while not world.done:
            goals = NearestFrontier().goals(world)
            for robot, cell in goals.items():
                # Every asked robot has targets, and goals are known free cells of its own map.
                assert len(world.targets(robot)) > 0
                assert world.local_map(robot).flat[cell] == FREE
            world.step(goals)
            steps += 1
            known = int((world.global_map != UNKNOWN).sum())
            assert known >= known_before, "explored area shrank"
            known_before = known
            assert agrees_with_truth(world.global_map, truth)
            for i in range(n_robots):
                assert agrees_with_truth(world.local_map(i), truth)
                # The global map is the union of the local maps.
                assert np.all(world.global_map[world.local_map(i) != UNKNOWN] != UNKNOWN)
            cells = world.cells()
            assert not truth[cells[:, 0], cells[:, 1]].any(), "a robot stands in an obstacle"
            assert steps < 5000
        m = world.metrics()
        assert m.completed and not m.truncated
        assert m.coverage >= 0.99
        assert np.all(np.diff(m.progress_coverage) >= 0)
        traj = np.concatenate([world.trajectory(i) for i in range(n_robots)])
        assert not truth[traj[:, 0], traj[:, 1]].any()
        # Every tick moves a moving robot by speed * dt: the distance never exceeds time * speed.
        assert max(m.robot_distance_m) <= m.time_s * config.speed_mps + 1e-6


@pytest.mark.slow
def test_default_world_on_paper_maps_reaches_99_percent():
    for seed in range(4):
        m = run_episode(ExplorationWorld(random_map(seed), WorldConfig(), seed=seed), NearestFrontier())
        assert m.completed and m.coverage >= 0.99, (seed, m.summary())


@pytest.mark.slow
def test_same_seed_reproduces_the_episode_exactly():
    grid = random_map(7)
    runs = []
    for _ in range(2):
        world = ExplorationWorld(grid, WorldConfig(n_robots=3), seed=11)
        m = run_episode(world, NearestFrontier())
        runs.append((m.summary(), world.trajectory(0).copy(), world.global_map.copy()))
    assert runs[0][0] == runs[1][0]
    assert np.array_equal(runs[0][1], runs[1][1])
    assert np.array_equal(runs[0][2], runs[1][2])
    other = ExplorationWorld(grid, WorldConfig(n_robots=3), seed=12)
    other.reset()
    a = ExplorationWorld(grid, WorldConfig(n_robots=3), seed=11)
    a.reset()
    assert not np.array_equal(a.cells(), other.cells())


def test_reset_with_a_new_seed_changes_the_starts_and_is_repeatable():
    world = ExplorationWorld(random_map(1), WorldConfig(n_robots=2), seed=0)
    world.reset(seed=5)
    first = world.cells().copy()
    world.reset(seed=6)
    assert not np.array_equal(first, world.cells())
    world.reset(seed=5)
    assert np.array_equal(first, world.cells())


def test_map_sharing_only_within_range():
    grid = open_map(60, 200)
    far = [[30, 10], [30, 190]]  # 18 m apart
    near = [[30, 90], [30, 110]]  # 2 m apart
    cfg = dict(n_robots=2, sensor_range_m=3.0)
    world = ExplorationWorld(grid, WorldConfig(comm_range_m=5.0, **cfg), starts=far)
    world.reset()
    m0, m1 = world.local_map(0), world.local_map(1)
    assert m0[30, 190] == UNKNOWN and m1[30, 10] == UNKNOWN
    assert world.teammates(0)["age_s"][1] == np.inf
    assert np.all(world.teammates(0)["cell"][1] == -1)
    world = ExplorationWorld(grid, WorldConfig(comm_range_m=5.0, **cfg), starts=near)
    world.reset()
    assert np.array_equal(world.local_map(0), world.local_map(1))
    heard = world.teammates(0)
    assert heard["age_s"][1] == 0.0 and tuple(heard["cell"][1]) == (30, 110)
    # Unlimited range shares across any distance.
    world = ExplorationWorld(grid, WorldConfig(comm_range_m=math.inf, **cfg), starts=far)
    world.reset()
    assert np.array_equal(world.local_map(0), world.local_map(1))


def test_robots_remember_what_they_heard_after_leaving_range():
    grid = open_map(60, 300)
    world = ExplorationWorld(grid, WorldConfig(n_robots=2, comm_range_m=3.0, sensor_range_m=2.0),
                             starts=[[30, 140], [30, 160]])
    world.reset()
    heard_at_start = world.teammates(0)["cell"][1].copy()
    while not world.done and world.time_s < 20:
        world.step(NearestFrontier().goals(world))
        apart = np.linalg.norm(world.cells()[0] - world.cells()[1]) * 0.1
        info = world.teammates(0)
        if apart > 3.0:
            # Out of range: what robot 0 knows of robot 1 is old, not its current cell.
            assert info["age_s"][1] > 0
            break
    else:
        pytest.fail("the robots never separated")
    # What it remembers is exactly where robot 1 stood when they last were in contact.
    heard_tick = round((world.time_s - info["age_s"][1]) / 0.1)
    assert info["cell"][1].tolist() == world.trajectory(1)[heard_tick].tolist()
    assert heard_at_start.tolist() == [30, 160]


@pytest.mark.slow
def test_robots_without_communication_scan_more_of_the_same_space():
    # Robots that never share maps re-explore each other's areas: more overlap on average.
    nf = NearestFrontier()
    cfg = dict(sensor_range_m=4.0, start_spread_m=None)
    shared, alone = [], []
    for seed in range(4):
        grid = random_map(seed)
        for comm, out in ((math.inf, shared), (0.0, alone)):
            world = ExplorationWorld(grid, WorldConfig(comm_range_m=comm, **cfg), seed=seed)
            out.append(run_episode(world, nf))
    assert all(m.completed for m in shared + alone)
    assert np.mean([m.overlap for m in alone]) > np.mean([m.overlap for m in shared]) + 0.1


def test_reward_terms_add_up_and_follow_the_paper():
    grid = random_map(2)
    weights = RewardWeights(new_area=1.0, repeat_area=0.5, time=2.0, decision=1.0, completion=100.0)
    world = ExplorationWorld(grid, WorldConfig(reward=weights), seed=3)
    world.reset()
    known = int((world.global_map != UNKNOWN).sum())
    t_prev = world.time_s
    results = []
    while not world.done:
        goals = NearestFrontier().goals(world)
        r = world.step(goals)
        now = int((world.global_map != UNKNOWN).sum())
        assert r.new_area_m2 == pytest.approx((now - known) * 0.01)
        assert r.elapsed_s == pytest.approx(world.time_s - t_prev)
        assert r.decisions == len(goals)
        assert r.repeat_area_m2 >= 0
        terms = r.reward_terms
        assert terms["explore"] == pytest.approx(r.new_area_m2)
        assert terms["repeat"] == pytest.approx(-0.5 * r.repeat_area_m2)
        assert terms["time"] == pytest.approx(-2.0 * r.elapsed_s)
        assert terms["decision"] == -len(goals)
        assert r.reward == pytest.approx(sum(terms.values()))
        known, t_prev = now, world.time_s
        results.append(r)
    assert results[-1].completed and results[-1].reward_terms["complete"] == 100.0
    assert all(r.reward_terms["complete"] == 0.0 for r in results[:-1])
    # Robots re-scan known space while they move: the repeat term is not always zero.
    assert sum(r.repeat_area_m2 for r in results) > 0


def test_time_cap_truncates():
    world = ExplorationWorld(random_map(4), WorldConfig(max_time_s=3.0), seed=0)
    m = run_episode(world, NearestFrontier())
    assert m.truncated and not m.completed
    assert m.time_s == pytest.approx(3.0)
    with pytest.raises(RuntimeError, match="over"):
        world.step({})


def test_default_time_cap_scales_with_map_area():
    big = random_map(0, size=444)
    assert ExplorationWorld(random_map(0), WorldConfig(), seed=0).max_time_s == pytest.approx(300.0)
    assert ExplorationWorld(big, WorldConfig(), seed=0).max_time_s == pytest.approx(1200.0)
    assert ExplorationWorld(big, WorldConfig(max_time_s=50.0), seed=0).max_time_s == 50.0


@pytest.mark.slow
def test_time_cap_ends_the_episode_even_when_a_robot_asks_on_its_last_tick():
    # Regression: a goal request on the final tick used to hide the cap, and the next step
    # ran past the end of the per-tick buffers.
    grid = random_map(8)
    for ticks in range(1, 60):
        world = ExplorationWorld(grid, WorldConfig(n_robots=3, max_time_s=ticks * 0.1), seed=1)
        m = run_episode(world, NearestFrontier())
        assert m.truncated and world.done
        assert world.time_s == pytest.approx(ticks * 0.1)


def test_paper_pipeline_episodes_always_end(small_map):
    for seed in range(2):
        world = ExplorationWorld(small_map(seed),
                                 WorldConfig(frontier_pipeline="paper", max_time_s=120.0), seed=seed)
        m = run_episode(world, NearestFrontier())
        assert m.outcome in ("completed", "exhausted", "truncated")
        assert m.time_s <= 120.0


def test_goals_are_checked():
    world = ExplorationWorld(random_map(5), WorldConfig(n_robots=2), seed=1)
    asking = world.reset()
    assert asking == [0, 1]
    robot = asking[0]
    local = world.local_map(robot)
    unknown = np.argwhere(local == UNKNOWN)[0]
    obstacle = np.argwhere(local == OBSTACLE)[0]
    good = NearestFrontier().goals(world)
    with pytest.raises(GoalError, match="unknown"):
        world.step({**good, robot: tuple(unknown)})
    with pytest.raises(GoalError, match="obstacle"):
        world.step({**good, robot: tuple(obstacle)})
    with pytest.raises(GoalError, match="outside"):
        world.step({**good, robot: (-1, 5)})
    with pytest.raises(GoalError, match="missing"):
        world.step({robot: good[robot]})
    with pytest.raises(GoalError, match="not asking"):
        world.step({**good, 7: good[robot]})
    with pytest.raises(GoalError, match="not asking"):
        world.targets(5)
    world.step(good)  # nothing above changed the world: the good goals still work


def test_unreachable_known_free_goal_is_rejected():
    occ = np.zeros((40, 60), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:, 15] = True  # a wall with a 1-cell gap: too narrow for the robot, the LiDAR sees through
    occ[20, 15] = False
    world = ExplorationWorld(GridMap(occ, 0.1), WorldConfig(n_robots=1, sensor_range_m=1.5), starts=[[20, 5]])
    assert world.reset() == [0]
    seen_beyond = np.argwhere(world.local_map(0)[:, 16:] == FREE)
    assert len(seen_beyond), "the LiDAR should see through the gap"
    r, c = seen_beyond[0]
    with pytest.raises(GoalError, match="not reachable"):
        world.step({0: (r, c + 16)})


def test_step_before_reset_fails():
    world = ExplorationWorld(random_map(0), WorldConfig(), seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        world.step({})


@pytest.mark.parametrize("field,value,match", [
    ("n_robots", 0, "n_robots"), ("n_robots", 9, "1..8"), ("n_robots", 2.5, "n_robots"),
    ("sensor_range_m", -1.0, "sensor_range_m"), ("speed_mps", 0.0, "speed_mps"), ("dt_s", 0.0, "dt_s"),
    ("dt_s", -0.1, "dt_s"), ("comm_range_m", -1.0, "comm_range_m"),
    ("comm_range_m", float("nan"), "comm_range_m"),
    ("robot_radius_m", -0.1, "robot_radius_m"), ("max_time_s", math.inf, "max_time_s"),
    ("frontier_pipeline", "canny", "frontier_pipeline"), ("min_frontier_size", 0, "min_frontier_size"),
])
def test_config_values_out_of_range_fail_naming_the_field(field, value, match):
    with pytest.raises(ConfigError, match=match):
        WorldConfig(**{field: value})


def test_config_from_dict():
    cfg = WorldConfig.from_dict({"n_robots": 3, "comm_range_m": "inf", "reward": {"completion": 50}})
    assert cfg.n_robots == 3 and math.isinf(cfg.comm_range_m) and cfg.reward.completion == 50
    with pytest.raises(ConfigError, match="n_robot"):
        WorldConfig.from_dict({"n_robot": 3})
    with pytest.raises(ConfigError, match="reward"):
        WorldConfig.from_dict({"reward": {"bonus": 1}})
    with pytest.raises(ConfigError, match="reward.time"):
        RewardWeights(time=float("nan"))


def test_bad_starts_fail():
    grid = random_map(0)
    inside = np.argwhere(grid.occupied[1:-1, 1:-1])[0] + 1
    with pytest.raises(PlacementError, match="inside an obstacle"):
        ExplorationWorld(grid, WorldConfig(n_robots=2), starts=[inside, [111, 111]])
    with pytest.raises(PlacementError, match="outside"):
        ExplorationWorld(grid, WorldConfig(n_robots=1), starts=[[500, 3]])
    with pytest.raises(PlacementError, match="2 .row, col. pairs"):
        ExplorationWorld(grid, WorldConfig(n_robots=2), starts=[[5, 5]])
    occ = grid.occupied.copy()
    near_wall = [1, 100]
    with pytest.raises(PlacementError, match="closer than robot_radius_m"):
        ExplorationWorld(GridMap(occ, 0.1), WorldConfig(n_robots=1), starts=[near_wall])


def test_starts_in_separate_regions_fail():
    occ = np.zeros((40, 40), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[:, 20] = True
    with pytest.raises(PlacementError, match="one connected"):
        ExplorationWorld(GridMap(occ, 0.1), WorldConfig(n_robots=2), starts=[[10, 10], [10, 30]])


def test_rooms_joined_only_by_a_diagonal_squeeze_are_separate_regions():
    # The planner never squeezes between two obstacles diagonally, so neither may placement.
    occ = np.ones((22, 22), dtype=bool)
    occ[1:11, 1:11] = False
    occ[11:21, 11:21] = False  # touches the first room only at the corner (10, 10)-(11, 11)
    grid = GridMap(occ, 0.1)
    cfg = WorldConfig(n_robots=2, robot_radius_m=0.0, sensor_range_m=2.0)
    with pytest.raises(PlacementError, match="one connected"):
        ExplorationWorld(grid, cfg, starts=[[5, 5], [15, 15]])
    world = ExplorationWorld(grid, cfg, seed=0)
    for seed in range(10):
        world.reset(seed=seed)
        rooms = {int(r >= 11) for r, _ in world.cells()}
        assert len(rooms) == 1, "random starts were drawn in two rooms"


def test_map_without_room_for_a_robot_fails():
    occ = np.ones((30, 30), dtype=bool)
    occ[10:12, 10:12] = False  # free, but narrower than the robot
    with pytest.raises(PlacementError, match="no free cell with clearance"):
        ExplorationWorld(GridMap(occ, 0.1), WorldConfig(n_robots=1))
    occ = np.ones((30, 30), dtype=bool)
    occ[10:14, 10:14] = False  # room for 4 robot centres only
    with pytest.raises(PlacementError, match="room for"):
        ExplorationWorld(GridMap(occ, 0.1), WorldConfig(n_robots=8))


def test_random_starts_lie_in_free_space_with_clearance_and_are_distinct():
    grid = random_map(9)
    world = ExplorationWorld(grid, WorldConfig(n_robots=8), seed=3)
    world.reset()
    cells = world.cells()
    assert len({tuple(c) for c in cells}) == 8
    for r, c in cells:
        assert not grid.occupied[r - 1 : r + 2, c - 1 : c + 2].any()


def test_frontiers_of_asking_robots_are_in_their_own_maps():
    world = ExplorationWorld(random_map(6), WorldConfig(n_robots=2, comm_range_m=2.0), seed=4)
    world.reset()
    for _ in range(20):
        if world.done:
            break
        for robot in world.asking:
            known = world.local_map(robot)
            frontier = frontier_mask(known, "robust")
            for cell in world.targets(robot).cells:
                r, c = divmod(int(cell), known.shape[1])
                assert known[r, c] == FREE
                assert frontier[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2].any()
        world.step(NearestFrontier().goals(world))


def test_a_waiting_robot_is_asked_again_when_its_map_changes():
    from tbde.world import dynamics as dyn

    occ = np.zeros((30, 200), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    world = ExplorationWorld(GridMap(occ, 0.1), WorldConfig(n_robots=2, comm_range_m=6.0, sensor_range_m=2.5),
                             starts=[[15, 10], [15, 190]])
    world.reset()
    # Make robot 1 wait, as if it had no target: only a change of its map may wake it.
    world._status[1] = dyn.WAITING
    world._asking.remove(1)
    world._targets.pop(1)
    map1 = world.local_map(1).copy()
    while not world.done:
        if 1 in world.asking:
            break
        assert np.array_equal(world.local_map(1), map1), "robot 1's map changed but it was not asked"
        world.step(NearestFrontier().goals(world))
    assert 1 in world.asking
    assert world._reason[1] == dyn.MAP_CHANGED
    assert not np.array_equal(world.local_map(1), map1)
    assert np.linalg.norm(world.cells()[0] - world.cells()[1]) * 0.1 <= 6.0


@pytest.mark.slow
def test_completion_rule_stops_at_the_explored_share():
    grid = random_map(11)
    for share in (0.9, 0.99):
        world = ExplorationWorld(grid, WorldConfig(completion_coverage=share), seed=2)
        m = run_episode(world, NearestFrontier())
        assert m.completed and m.coverage >= share
        # It stopped at the first tick that reached the share, not later.
        assert m.progress_coverage[-2] < share <= m.progress_coverage[-1]
    world = ExplorationWorld(grid, WorldConfig(completion_coverage=None), seed=2)
    full = run_episode(world, NearestFrontier())
    assert full.completed and full.time_s >= m.time_s


def test_start_spread_deploys_the_team_together():
    grid = random_map(12)
    for spread in (2.0, 10.0):
        world = ExplorationWorld(grid, WorldConfig(n_robots=4, start_spread_m=spread), seed=5)
        for seed in range(5):
            world.reset(seed=seed)
            cells = world.cells()
            gaps = np.linalg.norm(cells[:, None] - cells[None], axis=-1) * grid.resolution
            assert gaps.max() <= 2 * spread + 1e-9
    with pytest.raises(PlacementError, match="start_spread_m"):
        ExplorationWorld(grid, WorldConfig(n_robots=8, start_spread_m=0.1), seed=0).reset()
    with pytest.raises(ConfigError, match="start_spread_m"):
        WorldConfig(start_spread_m=-1.0)
    with pytest.raises(ConfigError, match="completion_coverage"):
        WorldConfig(completion_coverage=1.5)


def test_time_reward_return_is_minus_the_exploration_time(small_map):
    """kind=time: the return is -time + the completion bonus (+ the shaping potential's change)."""

    for shaping in (0.0, 50.0):
        reward = RewardWeights(kind="time", shaping=shaping, completion=10.0)
        world = ExplorationWorld(small_map(2), WorldConfig(n_robots=2, sensor_range_m=4.0, reward=reward),
                                 seed=4)
        world.reset()
        start = world.coverage()
        total = 0.0
        while not world.done:
            result = world.step({i: int(world.targets(i).cells[world.targets(i).nearest()])
                                 for i in world.asking})
            total += result.reward
            assert result.reward_terms["repeat"] == 0.0 and result.reward_terms["decision"] == 0.0
        m = world.metrics()
        expected = -m.time_s + 10.0 * m.completed + shaping * (world.coverage() - start)
        assert total == pytest.approx(expected, abs=1e-6)


def test_a_bad_reward_kind_is_named():

    with pytest.raises(ConfigError, match="reward.kind"):
        RewardWeights(kind="area")
    with pytest.raises(ConfigError, match="reward.shaping_gamma"):
        RewardWeights(kind="time", shaping_gamma=0.0)
