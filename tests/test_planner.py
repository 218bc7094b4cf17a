"""The planner API (`tbde.planner`): ROS-convention maps and metres in, the grid world's goals out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tbde.config import ConfigError
from tbde.methods import make_method
from tbde.planner import ExplorationPlanner, OccupancyGrid, TeamMessages
from tbde.world import ExplorationWorld, WorldConfig, random_map
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN
from tbde.world.types import GoalError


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


# -------------------------------------------------------------- issue 20: hostile input a ROS node can send
def _room(res: float = 0.1, origin=(0.0, 0.0)) -> OccupancyGrid:
    """A 40 x 40 map: a walled room (rows / cols 5..34) with an opening to the unknown on its east side."""
    known = np.full((40, 40), UNKNOWN, dtype=np.uint8)
    known[5:35, 5:35] = FREE
    known[5, 5:35] = known[34, 5:35] = known[5:35, 5] = known[5:35, 34] = OBSTACLE
    known[15:25, 34] = UNKNOWN
    return OccupancyGrid.from_known_map(known, res, origin)


def _room_poses(grid: OccupancyGrid):
    return [grid.centre_of(20, 20), grid.centre_of(15, 15)]


def _planner(method: str = "nearest_frontier") -> ExplorationPlanner:
    return ExplorationPlanner(method, 2, min_frontier_size=3)


@pytest.mark.parametrize("shape", [(6, 4), (2, 12), (1, 24), (24, 1), (4, 6, 1)])
def test_grid_data_of_another_shape_than_height_by_width_is_refused(shape):
    """A (width, height) array, or any other 2-D one with height * width values, was reshaped into another
    map; only (height * width,) and (height, width) are read."""
    data = (np.arange(24) % 100).astype(np.int8)
    assert OccupancyGrid(data, 6, 4, 0.1).shape == (4, 6)
    assert np.array_equal(OccupancyGrid(data.reshape(4, 6), 6, 4, 0.1).data, data.reshape(4, 6))
    with pytest.raises(ConfigError, match=r"grid\.data must be .*\(24,\).*\(4, 6\)"):
        OccupancyGrid(data.reshape(shape), 6, 4, 0.1)


@pytest.mark.parametrize("bad, field", [
    (dict(width=np.bool_(True)), "grid.width"),
    (dict(resolution=True), "grid.resolution"),
    (dict(resolution="0.1"), "grid.resolution"),
    (dict(resolution=1e300), "grid.resolution"),  # areas overflowed in the methods
    (dict(origin=("1", "2")), "grid.origin"),
    (dict(origin=(True, 0.0)), "grid.origin"),
    (dict(origin=1.0), "grid.origin"),
    (dict(origin=(1e300, 0.0)), "grid.origin"),
    (dict(data=[[0, 0, 0, 0]] * 2 + [[0, 0, "a", 0]]), "grid.data"),
    (dict(data=np.zeros(12, dtype=bool)), "grid.data"),
])
def test_bools_strings_and_unaddressable_frames_in_a_grid_are_refused(bad, field):
    args = dict(data=np.zeros(12, dtype=np.int8), width=4, height=3, resolution=0.1, origin=(0.0, 0.0)) | bad
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        OccupancyGrid(**args)


def test_numpy_numbers_in_a_grid_are_taken():
    grid = OccupancyGrid(np.zeros(12, dtype=np.int8), np.int64(4), np.int32(3), np.float32(0.05),
                         (np.float32(1), 2))
    assert (grid.shape, grid.origin) == ((3, 4), (1.0, 2.0)) and grid.resolution == pytest.approx(0.05)


@pytest.mark.parametrize("time_s", [math.nan, math.inf, -1.0, "x", True, None, np.array([1.0])])
def test_a_bad_clock_is_refused_naming_time_s(time_s):
    grid = _room()
    planner = _planner()
    with pytest.raises(ConfigError, match="time_s"):
        planner.plan([grid, grid], _room_poses(grid), time_s=time_s)
    assert planner.plan([grid, grid], _room_poses(grid), time_s=np.float32(2.5))[0] is not None


def test_a_clock_that_goes_back_within_an_episode_is_refused():
    grid = _room()
    planner = _planner()
    planner.plan([grid, grid], _room_poses(grid), time_s=5.0)
    planner.plan([grid, grid], _room_poses(grid), time_s=5.0)  # the same time again is fine
    with pytest.raises(ConfigError, match=r"time_s must be >= 5\.0"):
        planner.plan([grid, grid], _room_poses(grid), time_s=4.0)
    planner.reset()
    planner.plan([grid, grid], _room_poses(grid), time_s=4.0)


@pytest.mark.parametrize("other", [dict(res=0.05), dict(origin=(1.0, 0.0)), dict(origin=(0.0, -0.03))])
def test_a_frame_change_at_the_same_shape_is_refused_until_reset(other):
    """A new resolution or origin at the same shape was taken as the episode's frame, the old inflation kernel
    kept (the robot radius in the old cells)."""
    grid, moved = _room(), _room(**other)
    planner = _planner()
    planner.plan([grid, grid], _room_poses(grid))
    with pytest.raises(ConfigError, match=r"grids must be in this episode's frame .*reset\(\)"):
        planner.plan([moved, moved], _room_poses(moved))
    planner.reset()
    assert planner.plan([moved, moved], _room_poses(moved))[0] is not None
    fresh = _planner()
    fresh.plan([moved, moved], _room_poses(moved))
    assert np.array_equal(planner._kernel, fresh._kernel)  # the kernel is the new frame's


@pytest.mark.parametrize("asking", [[0.7], [True], ["1"], [np.bool_(False)], [1.0], 1, "1", {0: 1},
                                    [[0]], [0, 0], [2], [-1], np.array([0.0])])
def test_asking_must_be_distinct_robot_integers(asking):
    grid = _room()
    with pytest.raises(ConfigError, match="asking"):
        _planner().plan([grid, grid], _room_poses(grid), asking=asking)


@pytest.mark.parametrize("asking", [[np.int64(1)], (1,), range(1, 2), np.array([1]), [1], {1}])
def test_asking_takes_any_sequence_of_integers(asking):
    grid = _room()
    assert list(_planner().plan([grid, grid], _room_poses(grid), asking=asking)) == [1]


@pytest.mark.parametrize("poses", [[[True, False], [True, True]], [["a", "b"], ["c", "d"]], "xy",
                                   [(1.5, 1.5), None], [(1.5, 1.5), (1.5,)], [[1.5 + 1j, 1.5], [1.5, 1.5]]])
def test_bool_or_string_poses_are_refused_naming_poses(poses):
    grid = _room()
    with pytest.raises(ConfigError, match="poses"):
        _planner().plan([grid, grid], poses)


def _messages(grid: OccupancyGrid):
    pos = np.broadcast_to(np.array(_room_poses(grid)), (2, 2, 2)).copy()
    return pos, np.full((2, 2, 2), np.nan), np.zeros((2, 2))


@pytest.mark.parametrize("field, edit", [
    ("position", lambda p, g, a: p.__setitem__((1, 0), (100.0, 100.0))),
    ("position", lambda p, g, a: p.__setitem__((1, 0), (-0.01, 2.0))),
    ("position", lambda p, g, a: p.__setitem__((1, 0), (np.nan, np.nan))),  # heard now, no position
    ("position", lambda p, g, a: (p.__setitem__((1, 0), (np.nan, np.nan)), a.__setitem__((1, 0), 3.0))),
    ("position", lambda p, g, a: p.__setitem__((1, 0), (1.0, np.nan))),
    ("position", lambda p, g, a: p.__setitem__((1, 0), (np.inf, 1.0))),
    ("goal", lambda p, g, a: g.__setitem__((1, 0), (100.0, -5.0))),
    ("goal", lambda p, g, a: g.__setitem__((1, 0), (2.0, np.nan))),
])
def test_teammate_messages_outside_the_map_are_refused_naming_the_entry(field, edit):
    """They were dropped without a word (a teammate taken as never heard, a goal as none)."""
    grid = _room()
    pos, goal, age = _messages(grid)
    edit(pos, goal, age)
    with pytest.raises(ConfigError, match=rf"messages\.{field}\[1\]\[0\]"):
        _planner().plan([grid, grid], _room_poses(grid), TeamMessages(pos, goal, age))


def test_teammate_messages_may_say_never_heard_and_no_goal():
    grid = _room()
    pos, goal, age = _messages(grid)
    pos[1, 0] = np.nan
    age[1, 0] = np.inf  # never heard: no position
    goal[0, 1] = grid.centre_of(20, 30)  # a goal heard, another none (NaN)
    assert _planner().plan([grid, grid], _room_poses(grid), TeamMessages(pos, goal, age))[1] is not None
    with pytest.raises(ConfigError, match=r"messages\.position"):
        TeamMessages(np.full((2, 2, 2), "a"), goal, age)
    with pytest.raises(ConfigError, match="messages must be"):
        _planner().plan([grid, grid], _room_poses(grid), messages=(pos, goal, age))


def test_a_method_goal_off_its_targets_is_refused_naming_the_method():
    """A bug guard: the planner never passes on a goal that is not one of the robot's frontier targets."""
    grid = _room()
    planner = _planner()
    real = planner.method.goals
    planner.method.goals = lambda snapshot: {r: 5 * 40 + 20 for r in snapshot.asking}  # the north wall
    with pytest.raises(GoalError, match="nearest_frontier.*robot 0.*not one of its frontier targets"):
        planner.plan([grid, grid], _room_poses(grid))
    planner.method.goals = lambda snapshot: {0: real(snapshot)[0]}  # robot 1 left out
    with pytest.raises(GoalError, match="nearest_frontier.*robot 1"):
        planner.plan([grid, grid], _room_poses(grid))


def test_dme_drl_never_gives_a_wall_goal_on_a_nan_clock():
    """time_s=nan gave NaN decision ages, so NaN logits; the masked categorical's argmax over NaN is cell 0
    whatever the mask (the map's corner: the perimeter wall on a walled map), which went out as the goal.
    The clock is refused now; a NaN reaching the policy anyway is refused by the method and the guard."""
    grid = _room()
    planner = _planner("dme_drl")
    with pytest.raises(ConfigError, match="time_s"):
        planner.plan([grid, grid], _room_poses(grid), time_s=math.nan)
    planner._decided_s[:] = np.nan  # the NaN decision age that time_s=nan gave
    with pytest.raises(ValueError, match="dme_drl.*not finite"):
        planner.plan([grid, grid], _room_poses(grid), time_s=1.0)
    planner.reset()
    goals = planner.plan([grid, grid], _room_poses(grid), time_s=1.0)
    for xy in goals.values():
        assert grid.known_map()[grid.cell_of(xy)] == FREE
