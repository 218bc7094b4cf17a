"""How an episode ends: small frontier clusters count before the team gives up, coverage counts
the free space the team can reach or see, and an unmet completion rule is "exhausted"."""

import numpy as np

from tbde.methods.episode import run_episode
from tbde.methods.registry import make_method
from tbde.world import ExplorationWorld, GridMap, WorldConfig
from tbde.world.cells import FREE
from tbde.world.types import OUTCOMES

# Four robots in the right-hand room; the 2-cell corridor beside it is too narrow for them, so
# its frontier cells are unreachable although some of its cells can be seen from the room.
CORRIDOR = [
    "##############################",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "###########.....##############",
    "#.......#.......#..#.........#",
    "#..................#.........#",
    "#.......#..........#.........#",
    "#.......#..........#.........#",
    "#.......#..........#.........#",
    "#.......#..........#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#...............#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#............#",
    "#.......#.......#............#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#..#.........#",
    "#.......#.......#............#",
    "#.......#.......#..#.........#",
    "##############################",
]


def ascii_map(rows, name):
    return GridMap(np.array([[ch == "#" for ch in row] for row in rows]), resolution=0.1, name=name)


def rooms_map(side=39, door=4):
    """3 x 3 rooms of a 39 x 39 map with 1-cell walls and a door of `door` cells in every wall."""
    occ = np.zeros((side, side), dtype=bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    for k in (13, 26):
        occ[k, :] = occ[:, k] = True
        for mid in (6, 19, 32):
            occ[k, mid - door // 2 : mid - door // 2 + door] = False
            occ[mid - door // 2 : mid - door // 2 + door, k] = False
    return GridMap(occ, resolution=0.1, name="rooms")


def test_a_short_lidar_explores_every_room():
    # Issue 14: with a 0.5 m LiDAR every frontier cluster left was smaller than
    # min_frontier_size, and the team stopped early and called it done.
    config = WorldConfig(n_robots=3, sensor_range_m=0.5, robot_radius_m=0.1, max_time_s=300.0)
    for seed in range(3):
        m = run_episode(ExplorationWorld(rooms_map(), config, seed=seed), make_method("nearest_frontier"),
                        seed=seed)
        assert m.outcome == "completed" and m.coverage >= 0.99, (seed, m.summary())


def test_a_room_behind_a_gap_narrower_than_the_robot_is_not_missed():
    occ = np.zeros((30, 50), dtype=bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    occ[:, 24:30] = True  # a thick wall with a bent 1-cell tunnel: no robot passes, no LiDAR sees through
    occ[15, 24:27] = False
    occ[15:20, 27] = False
    occ[19, 27:30] = False
    world = ExplorationWorld(GridMap(occ, resolution=0.1, name="tunnel"),
                             WorldConfig(n_robots=2, sensor_range_m=4.0, robot_radius_m=0.1),
                             seed=0, starts=[(15, 5), (10, 10)])
    m = run_episode(world, make_method("nearest_frontier"))
    space = world._reachable
    assert not space[:, 30:].any() and not space[17, 27]  # the back room and the bent tunnel are out
    assert space[:, :24].sum() == (~occ[:, :24]).sum()  # the robots' own room counts whole
    # Before issue 14 this read "completed" at 0.45 coverage of the free space behind the starts.
    assert m.outcome == "completed" and m.coverage >= 0.99, m.summary()
    assert not ((world.global_map == FREE) & ~space).any()  # nothing seen lies outside the space


def test_an_episode_with_seeable_cells_but_no_reachable_frontier_is_exhausted():
    config = WorldConfig(n_robots=4, sensor_range_m=3.0, robot_radius_m=0.1, comm_range_m=1.0)
    world = ExplorationWorld(ascii_map(CORRIDOR, "corridor"), config, seed=14,
                             starts=[(24, 22), (8, 27), (20, 24), (14, 25)])
    m = run_episode(world, make_method("nearest_frontier"))
    assert m.outcome == "exhausted" and m.exhausted and not m.completed and not m.truncated
    assert 0.9 < m.coverage < 0.99
    assert m.summary()["outcome"] == "exhausted" and set(OUTCOMES) >= {"completed", "exhausted", "truncated"}
    # Every reachable frontier is gone: the team had nothing left to do.
    assert world.done


def test_exhausted_steps_end_the_episode_without_counting_as_completed():
    config = WorldConfig(n_robots=1, sensor_range_m=3.0, robot_radius_m=0.1)
    world = ExplorationWorld(ascii_map(CORRIDOR, "corridor"), config, seed=0, starts=[(14, 25)])
    world.reset()
    result = None
    while not world.done:
        result = world.step({i: world.targets(i).cells[0] for i in world.asking})
    m = world.metrics()
    if m.exhausted:
        assert result is None or (result.terminated and not result.completed and not result.truncated)
    else:
        assert m.completed and (result is None or result.completed)


def test_a_robot_that_outruns_or_outgrows_its_lidar_is_refused():
    import pytest

    from tbde.world import ConfigError
    grid = rooms_map()
    with pytest.raises(ConfigError, match=r"speed_mps \* dt_s must be at most the map resolution 0.1 m"):
        ExplorationWorld(grid, WorldConfig(speed_mps=1.5, dt_s=0.1))  # 1.5 cells a tick
    # with no tick given, the tick is derived from the map: one cell at 1.5 m/s
    assert ExplorationWorld(grid, WorldConfig(speed_mps=1.5)).config.dt_s == pytest.approx(0.1 / 1.5)
    with pytest.raises(ConfigError, match=r"at least 2 \* robot_radius_m \+ 1.42 cells \(0.441 m"):
        ExplorationWorld(grid, WorldConfig(sensor_range_m=0.4, robot_radius_m=0.15))
    ExplorationWorld(grid, WorldConfig(sensor_range_m=0.45, robot_radius_m=0.15, speed_mps=2.0, dt_s=0.05))


def test_a_slam_map_at_five_centimetres_runs_with_the_default_tick():
    """A ROS SLAM map (0.05 m per cell, TurtleBot3's) is explored with the defaults: the tick is the time
    to cross one cell (0.05 s at 1 m/s), not refused as 0.1 s would be, and the smallest frontier cluster
    is 1 m of frontier (20 cells), as on 0.1 m maps (10)."""
    fine = rooms_map(side=79, door=8)
    fine = GridMap(fine.occupied, resolution=0.05, name="rooms at 0.05 m")
    world = ExplorationWorld(fine, WorldConfig(n_robots=2, sensor_range_m=2.0, start_spread_m=None), seed=0)
    assert world.config.dt_s == 0.05 and WorldConfig().tick_s(0.1) == 0.1 and WorldConfig().dt_s is None
    # the smallest frontier cluster worth a trip is 1 m long on any cell size; a given size is kept
    assert world.config.min_frontier_size == 20
    assert [WorldConfig().frontier_cells(r) for r in (0.1, 0.4, 1.0)] == [10, 3, 2]
    assert WorldConfig(min_frontier_size=7).for_map(0.05).min_frontier_size == 7
    m = run_episode(world, make_method("nearest_frontier"), seed=0)
    assert m.completed and m.coverage >= 0.99
    assert abs(m.time_s - round(m.time_s / 0.05) * 0.05) < 1e-6  # whole ticks of 0.05 s
