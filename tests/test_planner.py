"""The planner API (`tbde.planner`): ROS-convention maps and metres in, the grid world's goals out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbde.methods import make_method
from tbde.planner import ExplorationPlanner, OccupancyGrid, TeamMessages
from tbde.world import ExplorationWorld, WorldConfig, random_map
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.config import ConfigError


def planner_inputs(world: ExplorationWorld):
    """What a robot stack would publish for the world's state: one OccupancyGrid per robot, poses and messages
    in metres. A robot's pose is the cell the world plans its next path from (the end of the segment it is on,
    where it stands whenever it asks from rest)."""
    res = world.grid.resolution
    grids = [OccupancyGrid.from_known_map(world.local_map(i), res, origin=(1.5, -2.0))
             for i in range(world.n)]
    frame = grids[0]

    def metres(rc):
        out = np.full(rc.shape[:-1] + (2,), np.nan)
        ok = rc[..., 0] >= 0
        for idx in zip(*np.nonzero(ok), strict=True):
            out[idx] = frame.centre_of(*rc[idx])
        return out

    heard = [world.teammates(i) for i in range(world.n)]
    messages = TeamMessages(metres(np.stack([h["cell"] for h in heard])),
                            metres(np.stack([h["goal"] for h in heard])),
                            np.stack([h["age_s"] for h in heard]))
    anchors = np.array([divmod(world._anchor(i), world.w) for i in range(world.n)])
    return grids, metres(anchors), messages


def flat(frame: OccupancyGrid, xy) -> int:
    r, c = frame.cell_of(xy)
    return r * frame.width + c


@pytest.mark.parametrize("method", ["nearest_frontier", "next_best_view", "coordinated_utility", "assignment",
                                    "planning_based", "random_frontier",
                                    pytest.param("tbde_net", marks=pytest.mark.slow),
                                    pytest.param("dme_drl", marks=pytest.mark.slow)])
def test_the_planner_gives_the_grid_world_methods_goals(method):
    """Driving a grid-world episode, the planner (fed ROS-style messages of the world's state) gives exactly
    the goals of the method run on the world, decision after decision."""
    config = WorldConfig(n_robots=3, comm_range_m=3.0, sensor_range_m=2.0)
    world = ExplorationWorld(random_map(7, size=96), config, seed=3)
    world.reset()
    reference = make_method(method)
    reference.reset(world.n)
    planner = ExplorationPlanner(method, 3, comm_range_m=3.0, sensor_range_m=2.0)
    decisions = 0
    while not world.done:
        goals = reference.goals(world)
        grids, poses, messages = planner_inputs(world)
        planned = planner.plan(grids, poses, messages, asking=world.asking, time_s=world.time_s)
        assert {r: flat(grids[0], xy) for r, xy in planned.items()} == goals, f"decision {decisions}"
        decisions += len(goals)
        world.step(goals)
    assert decisions > 100


def test_a_ros_grid_is_read_with_rows_from_the_origin_and_the_ros_thresholds():
    data = np.full((4, 5), -1, dtype=np.int8)  # ROS order: row 0 is the bottom (iy = 0)
    data[0, :] = 0
    data[1, 2] = 100
    data[2, 0] = 30  # uncertain: unknown
    data[3, 4] = 19  # free by map_server's 0.196
    grid = OccupancyGrid(data.ravel(), width=5, height=4, resolution=0.5, origin=(10.0, 20.0))
    known = grid.known_map()
    assert (known[3] == FREE).all() and known[2, 2] == OBSTACLE
    assert known[1, 0] == UNKNOWN and known[0, 4] == FREE
    assert grid.cell_of((10.1, 20.1)) == (3, 0) and grid.cell_of((12.4, 21.9)) == (0, 4)
    assert grid.centre_of(3, 0) == (10.25, 20.25)
    assert np.array_equal(OccupancyGrid.from_known_map(known, 0.5, (10.0, 20.0)).known_map(), known)


def test_a_robot_without_frontiers_gets_none_and_a_blocked_robot_escapes_its_wall():
    known = np.full((30, 30), FREE, dtype=np.uint8)
    known[0, :] = known[-1, :] = known[:, 0] = known[:, -1] = OBSTACLE
    closed = OccupancyGrid.from_known_map(known, 0.1)
    opened = known.copy()
    opened[10:20, 25:29] = UNKNOWN
    grid = OccupancyGrid.from_known_map(opened, 0.1)
    planner = ExplorationPlanner("nearest_frontier", 2, min_frontier_size=3)
    # robot 1 stands 0.1 m from the left wall: inside the wall's 0.15 m inflation
    poses = [closed.centre_of(15, 5), closed.centre_of(15, 1)]
    goals = planner.plan([closed, grid], poses)
    assert goals[0] is None
    r, c = grid.cell_of(goals[1])
    assert opened[r, c] == FREE and c >= 23


@pytest.mark.parametrize("bad, field", [
    (dict(data=np.zeros(11, dtype=np.int8)), "grid.data"),
    (dict(data=np.full(12, 101, dtype=np.int16)), "grid.data"),
    (dict(data=np.zeros(12, dtype=np.float32)), "grid.data"),
    (dict(resolution=0.0), "grid.resolution"),
    (dict(origin=(0.0, math.nan)), "grid.origin"),
])
def test_a_bad_grid_fails_naming_the_field(bad, field):
    args = dict(data=np.zeros(12, dtype=np.int8), width=4, height=3, resolution=0.1, origin=(0.0, 0.0)) | bad
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        OccupancyGrid(**args)


def test_bad_planner_input_fails_naming_the_field():
    known = np.full((20, 20), FREE, dtype=np.uint8)
    grid = OccupancyGrid.from_known_map(known, 0.1)
    with pytest.raises(ConfigError, match="method"):
        ExplorationPlanner("teleport", 2)
    planner = ExplorationPlanner("nearest_frontier", 2)
    with pytest.raises(ConfigError, match="grids"):
        planner.plan([grid], [(0.5, 0.5), (1.0, 1.0)])
    other = OccupancyGrid.from_known_map(known, 0.2)
    with pytest.raises(ConfigError, match=r"grids\[1\]"):
        planner.plan([grid, other], [(0.5, 0.5), (1.0, 1.0)])
    with pytest.raises(ConfigError, match=r"poses\[1\]"):
        planner.plan([grid, grid], [(0.5, 0.5), (5.0, 1.0)])
    with pytest.raises(ConfigError, match="poses"):
        planner.plan([grid, grid], [(0.5, 0.5)])
    with pytest.raises(ConfigError, match="asking"):
        planner.plan([grid, grid], [(0.5, 0.5), (1.0, 1.0)], asking=[2])
    with pytest.raises(ConfigError, match="messages.age_s"):
        TeamMessages(np.zeros((2, 2, 2)), np.zeros((2, 2, 2)), -np.ones((2, 2)))
