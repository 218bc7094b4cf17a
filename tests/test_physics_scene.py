"""The physics harness (issue 13): wall boxes, the compiled MuJoCo scene, LiDAR ray casts, log-odds
mapping and the robots' wheel dynamics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from tbde.physics import (
    Lidar,
    LidarConfig,
    LogOddsMap,
    MappingConfig,
    PhysicsConfig,
    RobotConfig,
    build_scene,
    cell_to_xy,
    merge,
    place_robots,
    wall_boxes,
    xy_to_cell,
)
from tbde.world import GridMap, random_map

RES = 0.1


def _bordered(h: int, w: int) -> np.ndarray:
    occ = np.zeros((h, w), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def _l_map() -> GridMap:
    occ = _bordered(40, 40)
    occ[10:30, 12:15] = True  # the L's upright
    occ[27:30, 15:28] = True  # its foot
    return GridMap(occ, resolution=RES, name="L")


# The box room: 4 m x 3 m inside a 1-cell wall, with a 0.4 m pillar (interior x 0.1..4.1, y 0.1..3.1).
ROOM_RECTS = [(-1.0, 0.0, 0.1, 3.2), (4.1, 0.0, 5.0, 3.2), (0.0, -1.0, 4.2, 0.1), (0.0, 3.1, 4.2, 5.0),
              (2.5, 2.0, 2.9, 2.4)]  # (x0, y0, x1, y1)


def _room() -> GridMap:
    occ = _bordered(32, 42)
    occ[8:12, 25:29] = True  # rows 8..11 cover y in [2.0, 2.4], cols 25..28 x in [2.5, 2.9]
    return GridMap(occ, resolution=RES, name="room")


def _ray_rect(px: float, py: float, angles: np.ndarray) -> np.ndarray:
    """Exact distance from (px, py) along each angle to the first of ROOM_RECTS (slab method)."""
    dx, dy = np.cos(angles), np.sin(angles)
    best = np.full(angles.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for x0, y0, x1, y1 in ROOM_RECTS:
            tx0, tx1 = (x0 - px) / dx, (x1 - px) / dx
            ty0, ty1 = (y0 - py) / dy, (y1 - py) / dy
            t_near = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
            t_far = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
            ok = (t_near <= t_far) & (t_near > 0)
            best = np.where(ok & (t_near < best), t_near, best)
    return best


def _scene(grid: GridMap, poses, **lidar):
    cfg = PhysicsConfig(lidar=lidar)
    model, index = build_scene(grid, len(poses), cfg.robot, cfg.timestep_s)
    data = mujoco.MjData(model)
    place_robots(model, data, index, poses)
    return cfg, model, data, index, Lidar(model, index, cfg.lidar)


# ------------------------------------------------------------------------------------------ cells, boxes
def test_cell_and_xy_conversions_invert_each_other_with_row_zero_on_top():
    rows, cols = np.mgrid[0:5, 0:7]
    x, y = cell_to_xy(rows, cols, 5, 0.2)
    assert y[0, 0] == pytest.approx(0.9) and y[4, 0] == pytest.approx(0.1)  # row 0 = largest y
    r, c = xy_to_cell(x, y, 5, 0.2)
    np.testing.assert_array_equal(r, rows)
    np.testing.assert_array_equal(c, cols)


def _assert_tiles(occ: np.ndarray, boxes: np.ndarray) -> None:
    count = np.zeros(occ.shape, dtype=int)
    for r0, c0, r1, c1 in boxes:
        assert r0 < r1 and c0 < c1
        count[r0:r1, c0:c1] += 1
    assert count.max() <= 1, "rectangles overlap"
    np.testing.assert_array_equal(count == 1, occ)


@pytest.mark.parametrize("grid", [random_map(5), _l_map()], ids=["random", "L"])
def test_wall_boxes_tile_the_obstacles_exactly_with_few_boxes(grid):
    occ = np.asarray(grid.occupied)
    boxes = wall_boxes(occ)
    _assert_tiles(occ, boxes)
    assert len(boxes) * 10 < occ.sum()


def test_wall_boxes_merge_identical_runs_and_handle_edge_cases():
    occ = np.zeros((6, 8), dtype=bool)
    occ[1:4, 2:5] = True  # one 3 x 3 block: one box
    occ[2, 7] = occ[5, :] = True
    boxes = wall_boxes(occ)
    _assert_tiles(occ, boxes)
    assert [1, 2, 4, 5] in boxes.tolist() and len(boxes) == 3
    assert wall_boxes(np.zeros((3, 3), dtype=bool)).shape == (0, 4)
    _assert_tiles(np.ones((4, 5), dtype=bool), wall_boxes(np.ones((4, 5), dtype=bool)))


# ------------------------------------------------------------------------------------------ the scene
def test_scene_wall_geoms_cover_exactly_the_obstacle_cells():
    grid = _l_map()
    model, index = build_scene(grid, 2, RobotConfig())
    pos = model.geom_pos[index.wall_geom_ids]
    size = model.geom_size[index.wall_geom_ids]
    h, w = grid.shape
    rows, cols = np.mgrid[0:h, 0:w]
    x, y = cell_to_xy(rows.ravel(), cols.ravel(), h, grid.resolution)
    inside = ((np.abs(x[:, None] - pos[None, :, 0]) < size[None, :, 0])
              & (np.abs(y[:, None] - pos[None, :, 1]) < size[None, :, 1]))
    assert inside.sum(axis=1).max() == 1
    np.testing.assert_array_equal(inside.any(axis=1).reshape(h, w), grid.occupied)
    assert (model.geom_group[index.wall_geom_ids] == 1).all()
    assert (model.geom_group[index.chassis_geom_ids] == 2).all()
    assert (model.geom_type[index.wall_geom_ids] == mujoco.mjtGeom.mjGEOM_BOX).all()
    assert model.nu == 4 and model.opt.timestep == pytest.approx(PhysicsConfig().timestep_s)
    assert model.body_subtreemass[index.body_ids] == pytest.approx([3.0, 3.0])


def test_open_edges_are_closed_by_border_walls():
    grid = GridMap(np.zeros((20, 30), dtype=bool), resolution=RES)  # 3 m x 2 m, no wall at all
    _, model, data, index, lidar = _scene(grid, [(1.0, 0.5, 0.0)])
    assert len(index.wall_geom_ids) == 4
    ranges = lidar.true_ranges(data, 0)
    expected = [3.0 - 1.0, 2.0 - 0.5, 1.0, 0.5]  # ahead, left, behind, right
    q = lidar.config.n_rays // 4
    np.testing.assert_allclose(ranges[[0, q, 2 * q, 3 * q]], expected, rtol=1e-6)


# ------------------------------------------------------------------------------------------ LiDAR
def test_true_ranges_match_the_analytic_distances_to_the_walls():
    pose = (1.3, 1.2, 0.3)
    _, _, data, index, lidar = _scene(_room(), [pose])
    np.testing.assert_allclose(index.robot_poses(data)[0], pose, atol=1e-9)
    ranges = lidar.true_ranges(data, 0)
    expected = _ray_rect(pose[0], pose[1], pose[2] + lidar.angles)
    np.testing.assert_allclose(ranges, expected, rtol=1e-6)
    assert ranges.min() > 0.5  # the robot's own chassis (0.15 m) is never seen


def test_noisy_ranges_and_dropouts_follow_the_config():
    cfg, _, data, _, lidar = _scene(_room(), [(1.3, 1.2, 0.3)], noise_std_m=0.02, dropout=0.05)
    truth = lidar.true_ranges(data, 0)
    rng = np.random.default_rng(1)
    scans = np.stack([lidar.scan(data, 0, rng) for _ in range(200)])
    finite = np.isfinite(scans)
    err = (scans - truth)[finite]
    assert np.abs(err).max() < 4.5 * 0.02  # 36 000 draws: 4.5 sigma is exceeded with p ~ 0.25
    assert np.abs(scans[0][finite[0]] - truth[finite[0]]).max() < 4 * 0.02
    assert err.std() == pytest.approx(0.02, rel=0.05) and abs(err.mean()) < 0.001
    assert 1 - finite.mean() == pytest.approx(0.05, abs=0.006)
    assert np.isnan(scans).mean() == pytest.approx(0.05, abs=0.006)  # a lost return: NaN, not "nothing"
    again = lidar.scan(data, 0, np.random.default_rng(1))
    np.testing.assert_array_equal(again, scans[0])  # seeded: reproducible


def test_lidar_sees_another_robot_but_never_its_own_body():
    _, _, data, _, lidar = _scene(_room(), [(1.0, 1.2, 0.0), (2.0, 1.2, math.pi)])
    r0, r1 = lidar.true_ranges(data, 0), lidar.true_ranges(data, 1)
    assert r0[0] == pytest.approx(1.0 - 0.15, abs=1e-6)  # straight ahead: robot 1's chassis
    assert r1[0] == pytest.approx(1.0 - 0.15, abs=1e-6)  # and robot 1 sees robot 0
    assert r0[lidar.config.n_rays // 2] == pytest.approx(0.9, rel=1e-6)  # behind robot 0: the wall at x = 0.1
    assert min(r0.min(), r1.min()) > 0.8


# ------------------------------------------------------------------------------------------ mapping
def test_log_odds_map_of_static_scans_matches_the_ground_truth():
    grid = _room()
    pose = (1.3, 1.2, 0.3)
    cfg, _, data, _, lidar = _scene(grid, [pose])
    lm = LogOddsMap(grid.shape, grid.resolution, cfg.mapping)
    rng = np.random.default_rng(2)
    for _ in range(5):
        lm.integrate(pose, lidar.angles, lidar.scan(data, 0, rng), cfg.lidar.range_m)
    known = lm.known()
    np.testing.assert_array_equal(lm.occupied()[known], grid.occupied[known])
    # In view: a free cell whose centre lies before the first wall along its bearing (dense exact rays).
    h, w = grid.shape
    x, y = cell_to_xy(*np.mgrid[0:h, 0:w], h, grid.resolution)
    bearing = np.arctan2(y - pose[1], x - pose[0])
    in_view = grid.free & (np.hypot(x - pose[0], y - pose[1]) < _ray_rect(pose[0], pose[1], bearing))
    assert lm.free()[in_view].mean() >= 0.9
    assert lm.occupied().sum() >= 100  # the walls and the pillar's lit faces
    grid_msg = lm.to_occupancy_grid()
    assert grid_msg.dtype == np.int8
    np.testing.assert_array_equal(grid_msg == -1, ~known)
    assert (grid_msg[lm.occupied()] >= 69).all() and (grid_msg[lm.free()] <= 32).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_log_odds_map_of_a_random_map_calls_no_cell_wrong(seed):
    """Staircase obstacle edges: rays clipping cell corners must neither clear wall cells nor mark free ones;
    lost returns (the default 1 % dropout) must not clear what lies behind a wall."""
    grid = random_map(seed, size=120)
    rng = np.random.default_rng(seed)
    # A start with no obstacle within 3 cells, so the robot fits.
    near = np.lib.stride_tricks.sliding_window_view(grid.occupied, (7, 7)).any(axis=(2, 3))
    rows, cols = np.nonzero(~near)
    k = rng.integers(len(rows))
    x, y = cell_to_xy(rows[k] + 3, cols[k] + 3, grid.shape[0], grid.resolution)
    pose = (float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
    cfg, _, data, _, lidar = _scene(grid, [pose], dropout=0.05)
    lm = LogOddsMap(grid.shape, grid.resolution, cfg.mapping)
    for _ in range(5):
        lm.integrate(pose, lidar.angles, lidar.scan(data, 0, rng), cfg.lidar.range_m)
    known = lm.known()
    assert known.sum() > 2000 and lm.occupied().sum() > 50
    np.testing.assert_array_equal(lm.occupied()[known], grid.occupied[known])


def test_a_return_off_a_teammate_clears_the_space_before_it_but_marks_no_wall():
    lm = LogOddsMap((20, 40), 0.1, MappingConfig())
    pose = (0.55, 1.05, 0.0)  # cell (row 9, col 5), facing +x along the row
    angles, ranges = np.zeros(1), np.array([1.0])
    lm.integrate(pose, angles, ranges, 5.0, obstacle=np.array([False]))
    row = lm.logodds[9]
    assert (row[5:16] < 0).all() and (row[16:] == 0).all()  # free up to the return (col 15), nothing behind
    lm.integrate(pose, angles, ranges, 5.0)
    assert row[15] > 0  # the same return off a wall marks the wall cell


def test_integrate_hits_the_wall_cell_and_clears_to_max_range_without_a_return():
    cfg = MappingConfig()
    lm = LogOddsMap((10, 20), 0.1, cfg)
    # From (0.55, 0.55) eastwards: a return at 1.35 m ends on the face x = 1.9 of cell column 19.
    lm.integrate((0.55, 0.55, 0.0), np.array([0.0]), np.array([1.35]), 5.0)
    row = lm.logodds[4]
    assert row[19] == pytest.approx(cfg.l_hit)
    np.testing.assert_allclose(row[5:19], cfg.l_miss)
    assert (row[:5] == 0).all() and (np.delete(lm.logodds, 4, axis=0) == 0).all()
    lm.integrate((0.55, 0.55, 0.0), np.array([math.pi / 2]), np.array([np.inf]), 0.3)
    np.testing.assert_allclose(lm.logodds[1:4, 5], cfg.l_miss)  # 0.3 m north: cells to y = 0.85
    assert lm.logodds[0, 5] == 0
    grid = lm.to_occupancy_grid()
    assert grid[4, 19] == round(100 / (1 + math.exp(-0.85))) and grid[0, 0] == -1


def test_merge_is_idempotent_commutative_and_associative():
    rng = np.random.default_rng(3)
    values = np.array([-4, -0.8, -0.4, 0, 0.4, 0.8, 4], dtype=np.float32)  # ties of |l| with both signs
    a, b, c = (rng.choice(values, size=(12, 15)) for _ in range(3))
    np.testing.assert_array_equal(merge([a, a]), a)
    np.testing.assert_array_equal(merge([a, b]), merge([b, a]))
    np.testing.assert_array_equal(merge([merge([a, b]), c]), merge([a, merge([b, c])]))
    np.testing.assert_array_equal(merge([a, b, c]), merge([c, a, b]))
    m = merge([a, b])
    assert (np.abs(m) >= np.maximum(np.abs(a), np.abs(b))).all()


# ------------------------------------------------------------------------------------------ dynamics
def _drive(model, data, index, ctrl, seconds: float) -> np.ndarray:
    """Step with the wheel commands `ctrl` (left, right); forward speed after every step."""
    data.ctrl[index.actuator_ids[0]] = ctrl
    speeds = []
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        speeds.append(index.robot_velocities(data)[0, 0])
    return np.array(speeds)


def test_robot_drives_straight_turns_in_place_and_accelerates_within_its_torque():
    cfg, model, data, index, _ = _scene(GridMap(_bordered(40, 40), resolution=RES), [(1.0, 2.0, 0.0)])
    robot = cfg.robot
    _drive(model, data, index, [0.0, 0.0], 0.1)  # settle on the contacts
    start = index.robot_poses(data)[0]
    wheel = robot.max_wheel_speed_rps
    speeds = _drive(model, data, index, [wheel, wheel], 1.0)
    x, y, yaw = index.robot_poses(data)[0] - start
    assert x > 0.5 and abs(y) < 0.005 and abs(yaw) < 0.005
    accel = np.convolve(np.diff(speeds) / model.opt.timestep, np.ones(4) / 4, mode="valid")
    limit = 2 * robot.torque_limit_nm / (robot.wheel_radius_m * robot.mass_kg)
    print(f"peak acceleration {accel.max():.3f} m/s^2 (torque limit allows {limit:.3f})")
    assert 0.8 * limit < accel.max() <= 1.02 * limit
    tenth = round(0.1 / model.opt.timestep) - 1  # the speed after 0.1 s
    assert speeds[tenth] < 0.3  # it ramps up, no jump
    assert speeds[-1] == pytest.approx(robot.max_speed_mps, rel=0.01)

    _drive(model, data, index, [-wheel, -wheel], 1.0)  # brake and reverse to a stop near the start
    _drive(model, data, index, [0.0, 0.0], 0.5)
    before = index.robot_poses(data)[0]
    _drive(model, data, index, [-wheel / 2, wheel / 2], 1.0)
    after = index.robot_poses(data)[0]
    assert np.hypot(*(after[:2] - before[:2])) < 0.01
    rate = index.robot_velocities(data)[0, 1]
    assert rate == pytest.approx(wheel * robot.wheel_radius_m / robot.wheel_base_m, rel=0.02)


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("n", [0, 9])
def test_build_scene_refuses_a_bad_team_size(n):
    with pytest.raises(ValueError, match="n_robots"):
        build_scene(_room(), n, RobotConfig())


def test_bad_maps_and_configs_fail_early_naming_the_field():
    with pytest.raises(ValueError, match="map"):
        build_scene(GridMap(np.ones((5, 5), dtype=bool)), 1, RobotConfig())
    with pytest.raises(ValueError, match="map"):
        build_scene(np.zeros((5, 5), dtype=bool), 1, RobotConfig())
    with pytest.raises(ValueError, match="radius"):
        PhysicsConfig.from_dict({"robot": {"radius": 0.2}})
    with pytest.raises(ValueError, match="lidar_rays"):
        PhysicsConfig.from_dict({"lidar_rays": 90})
    with pytest.raises(ValueError, match="robot.radius_m"):
        RobotConfig(radius_m=-0.1)
    with pytest.raises(ValueError, match="lidar.dropout"):
        LidarConfig(dropout=1.0)
    with pytest.raises(ValueError, match="robot.wheel_torque_nm"):
        RobotConfig(wheel_torque_nm=0.01)
    with pytest.raises(ValueError, match="mapping.l_free"):
        MappingConfig(l_free=0.1)
    with pytest.raises(ValueError, match="lidar.sensor_height_m"):
        _scene(_room(), [(1.0, 1.0, 0.0)], sensor_height_m=0.3)  # above the chassis: robots unseen
    with pytest.raises(ValueError, match="poses"):
        _scene(_room(), [(1.0, 1.0)])
    with pytest.raises(ValueError, match="pose"):
        LogOddsMap((10, 10), 0.1, MappingConfig()).integrate((5.0, 0.5, 0.0), [0.0], [1.0], 2.0)
    assert PhysicsConfig.from_dict({"robot": {"mass_kg": 4.0}}).robot.torque_limit_nm == pytest.approx(
        1.5 * 4.0 * 1.5 * 0.035 / 2)
