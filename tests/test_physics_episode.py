"""The physics episode (issue 13): the controller within its limits, short episodes end to end, determinism,
odometry drift, what the team hears and merges, and bad input naming the field.

The planner API's goals equal the grid world's (tests/test_planner.py); the scene, LiDAR and mapping have
their own tests (tests/test_physics_scene.py).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from tbde.config import ConfigError
from tbde.physics.config import RobotConfig
from tbde.physics.control import ControlConfig, PurePursuit, wheel_speeds
from tbde.physics.deploy import physics_planner
from tbde.physics.harness import PhysicsEpisode
from tbde.physics.metrics import OUTCOMES
from tbde.physics.sim_config import SimConfig
from tbde.planner import ExplorationPlanner, OccupancyGrid, TeamMessages
from tbde.world import ExplorationWorld, GridMap, WorldConfig, random_map
from tbde.world.cells import FREE, OBSTACLE, UNKNOWN

RES = 0.1


def _starts(grid: GridMap, n: int, cfg: SimConfig, seed: int = 0) -> np.ndarray:
    """The grid world's start cells for the seed (what the Table 3 protocol pairs the episodes on)."""
    world = ExplorationWorld(grid, WorldConfig(n_robots=n, robot_radius_m=cfg.planning_radius_m), seed=seed)
    world.reset()
    return world.cells()


def _episode(grid: GridMap, n: int = 2, seed: int = 0, cfg: SimConfig | None = None, starts=None,
             method: str = "nearest_frontier") -> PhysicsEpisode:
    cfg = SimConfig() if cfg is None else cfg
    starts = _starts(grid, n, cfg, seed) if starts is None else starts
    return PhysicsEpisode(grid, physics_planner(method, n, cfg), cfg, starts, seed=seed)


def _clearance(grid: GridMap, xy: np.ndarray) -> np.ndarray:
    """Exact distance (m) from each point (k, 2) to the nearest obstacle cell's square."""
    h, _ = grid.shape
    rr, cc = np.nonzero(grid.occupied)
    x0, y0 = cc * grid.resolution, (h - 1 - rr) * grid.resolution
    dx = np.maximum(np.maximum(x0[None] - xy[:, :1], 0.0), xy[:, :1] - (x0[None] + grid.resolution))
    dy = np.maximum(np.maximum(y0[None] - xy[:, 1:], 0.0), xy[:, 1:] - (y0[None] + grid.resolution))
    return np.hypot(dx, dy).min(axis=1)


def _room_map(h: int, w: int) -> np.ndarray:
    occ = np.zeros((h, w), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


# ------------------------------------------------------------------------ one recorded episode, many checks
# one xdist worker runs this module: its module fixture is built once
pytestmark = pytest.mark.xdist_group("physics_episode")


@pytest.fixture(scope="module")
def recorded():
    """A 2-robot episode on an 8 m random map, with every control period's commands, wheel speeds, measured
    speeds and contacts recorded (on_frame every period)."""
    grid = random_map(2, size=80)
    ep = _episode(grid)
    frames = []

    def record(e: PhysicsEpisode):
        touching = {p[0] for p in e.contacts} | {p[1] for p in e.contacts if p[1] >= 0}
        frames.append((e.t, np.array([[c.v, c.w] for c in e.controllers]),
                       e.data.ctrl[e.index.actuator_ids].copy(),
                       e.index.robot_velocities(e.data)[:, 0].copy(),
                       np.array([i in touching for i in range(e.n)])))

    metrics = ep.run(on_frame=record, frame_every_s=1.0 / ep.config.control.rate_hz)
    # One frame per period: the last call repeats the final state when the team ran out of goals.
    frames = [f for k, f in enumerate(frames) if k == 0 or f[0] > frames[k - 1][0]]
    t, cmd, ctrl, speed, touch = (np.array([f[k] for f in frames]) for k in range(5))
    return dict(grid=grid, ep=ep, metrics=metrics, t=t, cmd=cmd, ctrl=ctrl, speed=speed, touch=touch)


@pytest.mark.slow  # the recorded 2-robot MuJoCo episode
def test_a_short_two_robot_episode_completes_with_a_true_map_and_no_robot_in_a_wall(recorded):
    m, ep, grid = recorded["metrics"], recorded["ep"], recorded["grid"]
    assert m.outcome == "completed" and m.completed
    assert m.coverage >= 0.99 and m.map_agreement >= 0.98
    assert 1.0 < m.time_s < ep.max_time_s and m.decisions >= 4 and m.distance_m > 5.0
    assert [len(tr) for tr in m.trajectories] == [len(recorded["t"])] * 2  # one point per period
    radius = ep.config.physics.robot.radius_m
    for trail in m.trajectories:
        # MuJoCo's soft contacts let a chassis that touches a wall sink into it by about a millimetre
        assert _clearance(grid, trail).min() > radius - 0.005
        rows, cols = np.floor(grid.shape[0] - trail[:, 1] / RES).astype(int), np.floor(trail[:, 0] / RES)
        assert not grid.occupied[rows, cols.astype(int)].any()
    assert all(goal[1] in (0, 1) for goal in m.goals) and len(m.goals) == m.decisions


@pytest.mark.slow  # the recorded 2-robot MuJoCo episode
def test_commanded_speeds_never_change_faster_than_the_acceleration_limits_in_an_episode(recorded):
    robot, rate = recorded["ep"].config.physics.robot, recorded["ep"].config.control.rate_hz
    cmd = np.concatenate([np.zeros((1, 2, 2)), recorded["cmd"]])  # controllers start at rest
    step = np.abs(np.diff(cmd, axis=0))
    assert step[..., 0].max() <= robot.max_accel_mps2 / rate + 1e-12
    assert step[..., 1].max() <= robot.max_turn_accel_rps2 / rate + 1e-12
    assert step[..., 0].max() == pytest.approx(robot.max_accel_mps2 / rate)  # the limit is used, not avoided
    assert np.abs(cmd[..., 0]).max() <= robot.max_speed_mps and np.abs(cmd[..., 0]).max() > 0.9
    assert np.abs(cmd[..., 1]).max() <= robot.max_turn_rate_rps
    assert np.abs(recorded["ctrl"]).max() <= robot.max_wheel_speed_rps * (1 + 1e-12)


@pytest.mark.slow  # the recorded 2-robot MuJoCo episode
def test_measured_forward_acceleration_stays_within_what_the_wheel_torque_allows(recorded):
    """Without contacts only the wheels push the body: 2 * torque / (wheel radius * mass) at most. The servo
    lags the 1.5 m/s^2 ramp and then catches up at up to that limit: over a 0.05 s period the peak is 1.78
    here and up to 1.98 on other maps, against 2.25 (the scene test measured 2.16 over 0.02 s). The 3 %
    covers the body pitching on its floor contacts, which makes the body origin's speed ring a little.
    Periods with a wall or robot contact are left out: a knock decelerates the body far beyond any
    motor (8.9 m/s^2 seen)."""
    robot, rate = recorded["ep"].config.physics.robot, recorded["ep"].config.control.rate_hz
    accel = np.abs(np.diff(recorded["speed"], axis=0)) * rate
    free = ~recorded["touch"][1:]
    assert free.mean() > 0.95
    limit = 2 * robot.torque_limit_nm / (robot.wheel_radius_m * robot.mass_kg)
    peak = accel[free].max()
    print(f"peak measured acceleration {peak:.3f} m/s^2 (torque limit {limit:.3f})")
    assert robot.max_accel_mps2 <= peak <= 1.03 * limit
    assert np.abs(recorded["speed"]).max() <= 1.05 * robot.max_speed_mps


@pytest.mark.slow
def test_wall_collisions_count_every_knock_even_between_control_periods(monkeypatch):
    """An independent count from every physics step: a control period in which a robot's body touches a wall
    at any step, after one in which it did not, is one collision (so a knock shorter than a period counts,
    and a robot sliding along a wall is one collision)."""
    # no safety margin and a long lookahead: corners get cut, so there are knocks to count
    cfg = SimConfig(safety_margin_m=0.0, control=ControlConfig(lookahead_min_m=0.8, lookahead_gain_s=1.0,
                                                               stop_distance_m=0.01))
    ep = _episode(random_map(6, size=100), cfg=cfg, seed=6)
    names = [ep.model.geom(g).name for g in range(ep.model.ngeom)]
    kind = np.array([n.split("_")[0] if n.startswith("robot") else "wall" if n.startswith(("wall", "border_"))
                     else "" for n in names])
    real_step, steps = mujoco.mj_step, []

    def observed(model, data, nstep=1):
        for _ in range(nstep):
            real_step(model, data)
            pairs = kind[data.contact.geom[:data.ncon]]
            steps.append({r for a, b in pairs if "wall" in (a, b) for r in (a, b) if r.startswith("robot")})

    monkeypatch.setattr(mujoco, "mj_step", observed)
    m = ep.run()
    substeps = round(1.0 / (ep.config.control.rate_hz * ep.config.physics.timestep_s))
    periods = [set().union(*steps[k:k + substeps]) for k in range(0, len(steps), substeps)]
    onsets = sum(len(now - before) for before, now in zip([set()] + periods[:-1], periods, strict=True))
    assert onsets >= 1 and m.wall_collisions == onsets


# ------------------------------------------------------------------------------------------ the controller
@pytest.mark.parametrize("robot", [RobotConfig(), RobotConfig(max_accel_mps2=0.5, max_turn_accel_rps2=2.0,
                                                             max_speed_mps=0.6)], ids=["default", "slow"])
def test_pure_pursuit_keeps_every_command_within_the_speed_and_acceleration_limits(robot):
    """Random paths followed by a unicycle driving the commands, random clearances ahead, abrupt jumps of the
    pose and switches to stopping and to recovery moves."""
    control = ControlConfig()
    ctl = PurePursuit(robot, control)
    rng = np.random.default_rng(0)
    dt = 1.0 / control.rate_hz
    dv, dw = robot.max_accel_mps2 * dt, robot.max_turn_accel_rps2 * dt
    prev, peak = np.zeros(2), np.zeros(2)
    pose = np.zeros(3)
    for k in range(4000):
        if k % 60 == 0:  # a new path (waypoints 0.1 m to 1 m apart) and a new pose near its start
            path = np.cumsum(rng.normal(0, rng.choice([0.1, 0.4, 1.0]), (rng.integers(2, 40), 2)), axis=0)
            pose = np.array([*path[0] + rng.normal(0, 0.3, 2), rng.uniform(-np.pi, np.pi)])
            clearance = rng.choice([math.inf, rng.uniform(0, 3)])
        mode = rng.random()
        if mode < 0.9:
            v, w = ctl.command(pose, path, clearance)
        elif mode < 0.95:
            v, w = ctl.stop()
        else:
            v, w = ctl.drive(*rng.normal(0, 5.0, 2))
        assert abs(v - prev[0]) <= dv + 1e-12 and abs(w - prev[1]) <= dw + 1e-12, k
        assert abs(v) <= robot.max_speed_mps + 1e-12 and abs(w) <= robot.max_turn_rate_rps + 1e-12, k
        pose += [v * math.cos(pose[2]) * dt, v * math.sin(pose[2]) * dt, w * dt]
        prev = np.array([v, w])
        peak = np.maximum(peak, np.abs(prev))
    assert peak[0] > 0.9 * robot.max_speed_mps and peak[1] > 0.9 * robot.max_turn_rate_rps  # limits reached


def test_wheel_speeds_stay_under_the_top_wheel_speed_and_keep_the_arc():
    robot = RobotConfig()
    rng = np.random.default_rng(1)
    top, r, b = robot.max_wheel_speed_rps, robot.wheel_radius_m, robot.wheel_base_m
    scaled = 0
    for v, w in np.concatenate([rng.normal(0, 1.5, (2000, 2)) * [1, 3], [[1.0, 3.0], [0.0, -3.0], [-1, 0]]]):
        left, right = wheel_speeds(v, w, robot)
        assert max(abs(left), abs(right)) <= top * (1 + 1e-12)
        v_out, w_out = r * (left + right) / 2, r * (right - left) / b
        if max(abs(v - w * b / 2), abs(v + w * b / 2)) / r <= top:
            assert (v_out, w_out) == pytest.approx((v, w), abs=1e-12)
        else:
            scaled += 1
            assert max(abs(left), abs(right)) == pytest.approx(top)  # as fast as allowed
            factor = v_out / v if abs(v) > abs(w) else w_out / w
            assert 0 < factor < 1 and (v_out, w_out) == pytest.approx((factor * v, factor * w), abs=1e-9)
    assert scaled > 100


# ------------------------------------------------------------------------------------------ determinism
def test_the_same_seed_gives_the_same_episode_and_another_seed_another_one():
    grid = random_map(3, size=60)
    first, again = _episode(grid, seed=0).run(), _episode(grid, seed=0).run()
    timing = {"wall_s", "real_time_factor"}
    strip = lambda s: {k: v for k, v in s.items() if k not in timing}
    assert strip(first.summary()) == strip(again.summary())
    assert first.goals == again.goals
    for a, b in zip(first.trajectories, again.trajectories, strict=True):
        np.testing.assert_array_equal(a, b)
    cfg = SimConfig()
    assert not np.array_equal(_starts(grid, 2, cfg, 0), _starts(grid, 2, cfg, 1))
    same_starts = _starts(grid, 2, cfg, 0)
    poses = [_episode(grid, seed=s, starts=same_starts).true_poses() for s in (0, 1)]
    np.testing.assert_allclose(poses[0][:, :2], poses[1][:, :2])
    assert (np.abs(poses[0][:, 2] - poses[1][:, 2]) > 1e-3).all()  # the seed draws the headings
    other = _episode(grid, seed=1, starts=same_starts).run()
    assert not np.array_equal(other.trajectories[0], first.trajectories[0])


def test_with_odometry_noise_the_maps_are_built_from_drifting_poses():
    grid = random_map(0, size=80)
    ep = _episode(grid, cfg=SimConfig(odometry_noise=0.05))
    used = []  # per scan folded into a map: (the pose used, the robot's estimated pose, its true pose)
    for i, lm in enumerate(ep.maps):
        def spy(pose, *args, _integrate=lm.integrate, _i=i, **kwargs):
            used.append((np.array(pose), ep.estimated_poses()[_i], ep.true_poses()[_i]))
            return _integrate(pose, *args, **kwargs)
        lm.integrate = spy
    m = ep.run()
    assert m.outcome in OUTCOMES and m.distance_m > 1.0 and m.coverage > 0.9
    pose, est, true = (np.array(a) for a in zip(*used, strict=True))
    np.testing.assert_array_equal(pose, est)
    err = np.abs(pose - true)
    assert err[:2].max() == 0.0  # the first scans: no drift yet
    assert err[:, :2].max() > 1e-3 and err[:, 2].max() > 1e-3
    assert (err[len(err) // 2:, :2].max(axis=1) > 0).all()  # and from then on it stays


# ------------------------------------------------------------------------------------------ communication
def _two_rooms() -> tuple[GridMap, np.ndarray]:
    """Two sealed 3 m x 3 m rooms side by side, one robot in each, a pillar in each room."""
    occ = _room_map(32, 64)
    occ[:, 31:33] = True
    occ[12:20, 20:24] = occ[12:20, 40:44] = True
    return GridMap(occ, resolution=RES, name="two_rooms"), np.array([[16, 8], [16, 55]])


@pytest.mark.parametrize("comm", [0.01, math.inf], ids=["out_of_range", "unlimited"])
def test_robots_merge_maps_and_hear_each_other_only_within_comm_range(comm):
    grid, starts = _two_rooms()
    ep = _episode(grid, cfg=SimConfig(comm_range_m=comm), starts=starts)
    frames = []
    ep_rate = ep.config.control.rate_hz
    every = 1.0 / ep.config.comm_rate_hz

    def record(e: PhysicsEpisode):
        frames.append((e.t, [m.logodds.copy() for m in e.maps], e.messages()))

    m = ep.run(on_frame=record, frame_every_s=every)
    # small rooms: pockets behind the pillars under min_frontier_size may stay unseen (then 'exhausted')
    assert m.outcome in ("completed", "exhausted") and m.coverage > 0.95
    assert round(every * ep_rate) == round(ep_rate / ep.config.comm_rate_hz)  # frames at the comm ticks
    frames = frames[:-1]  # every call but the last follows a communication tick (the first: at t = 0)
    assert len(frames) >= 2
    room_b = np.zeros(grid.shape, dtype=bool)
    room_b[1:-1, 34:-1] = True
    for _, maps, messages in frames:
        off = ~np.eye(2, dtype=bool)
        if comm == math.inf:
            np.testing.assert_array_equal(maps[0], maps[1])
            assert (messages.age_s == 0).all() and np.isfinite(messages.position).all()
        else:
            assert not np.array_equal(maps[0], maps[1])
            assert (maps[0][room_b] == 0).all()  # robot 0 never saw into room B, nor heard of it
            assert np.isinf(messages.age_s[off]).all() and np.isnan(messages.position[off]).all()
    seen_in_b = int(((ep.known_map(0) == FREE) & room_b).sum())  # of its 838 free cells
    assert seen_in_b > 500 if comm == math.inf else seen_in_b == 0


# ------------------------------------------------------------------------------------------ episode ends
def test_a_team_left_without_reachable_frontiers_ends_exhausted_not_at_the_time_cap():
    """The two robots get no goal at different times; once the whole team waits they must ask together, or
    the episode ran to its time cap (44 s here) as 'truncated'."""
    m = _episode(random_map(2, size=60)).run()
    assert m.outcome == "exhausted" and m.coverage < 0.99
    assert m.time_s < 10.0


def test_a_planner_reset_after_an_episode_runs_the_next_on_another_map_like_a_new_one():
    cfg = SimConfig()
    planner = physics_planner("nearest_frontier", 2, cfg)
    grid_a, grid_b = random_map(3, size=60), random_map(1, size=80)
    PhysicsEpisode(grid_a, planner, cfg, _starts(grid_a, 2, cfg), seed=0).run()
    planner.reset()
    reused = PhysicsEpisode(grid_b, planner, cfg, _starts(grid_b, 2, cfg), seed=0).run()
    fresh = _episode(grid_b).run()
    assert reused.goals == fresh.goals and reused.outcome == fresh.outcome


# ------------------------------------------------------------------------------------------ bad input
def test_a_robot_wider_than_every_corridor_fails_naming_the_robot_radius():
    occ = np.ones((40, 40), dtype=bool)
    occ[5:35, 5:8] = occ[5:8, 5:35] = occ[20:23, 5:35] = False  # 0.3 m wide corridors
    grid = GridMap(occ, resolution=RES, name="corridors")
    with pytest.raises(ValueError, match=r"physics\.robot\.radius_m") as err:
        _episode(grid, starts=[[10, 6], [21, 20]])
    assert "corridors" in str(err.value)
    room = _room_map(40, 60)
    room[:, 20:] = True
    room[19:22, 20:59] = False  # a 2 m room with a 0.3 m corridor; robot 1 starts deep in it
    with pytest.raises(ValueError, match=r"physics\.robot\.radius_m.*robot 1 .*start"):
        _episode(GridMap(room, resolution=RES), starts=[[10, 10], [20, 50]])


@pytest.mark.parametrize("starts", [np.zeros((3, 2)), np.array([5, 5]), [[0, 0], [10, 10]],
                                    [[10, 10], [-1, 10]], [[10, 10], [10, 60]]],
                         ids=["three_for_two", "flat", "on_wall", "negative", "outside"])
def test_bad_starts_fail_naming_starts(starts):
    with pytest.raises(ValueError, match="starts"):
        _episode(GridMap(_room_map(30, 30), resolution=RES), starts=starts)


def test_an_unknown_method_fails_naming_method():
    with pytest.raises(ValueError, match="method"):
        physics_planner("teleport", 2, SimConfig())


@pytest.mark.parametrize("bad, field", [
    (dict(comm_rate_hz=0), "comm_rate_hz"),
    (dict(comm_range_m=-1.0), "comm_range_m"),
    (dict(completion_coverage=1.5), "completion_coverage"),
    (dict(control=dict(rate_hz=30.0)), "control.rate_hz"),  # 6.67 physics steps of 5 ms
    (dict(control=ControlConfig(rate_hz=400.0)), "control.rate_hz"),  # half a physics step
    (dict(odometry_noise=1.0), "odometry_noise"),
    (dict(max_stuck_per_goal=0), "max_stuck_per_goal"),
    (dict(safety_margin_m=-0.1), "safety_margin_m"),
    (dict(retry_s=math.inf), "retry_s"),
])
def test_bad_sim_config_fails_naming_the_field(bad, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        SimConfig(**bad)


def test_bad_planner_grids_and_messages_fail_naming_the_field():
    """What tests/test_planner.py leaves out: grid sizes, a map that changes shape within an episode (a new
    one only after reset()), messages for the wrong team, thresholds."""
    with pytest.raises(ConfigError, match=r"grid\.width"):
        OccupancyGrid(np.zeros(4, dtype=np.int8), width=2, height=2, resolution=0.1)
    with pytest.raises(ConfigError, match=r"grid\.height"):
        OccupancyGrid(np.zeros(12, dtype=np.int8), width=4, height=3.0, resolution=0.1)
    known = np.full((20, 20), FREE, dtype=np.uint8)
    known[0, :] = known[-1, :] = known[:, 0] = known[:, -1] = OBSTACLE
    known[5:15, 12:18] = UNKNOWN
    small = OccupancyGrid.from_known_map(known, 0.1)
    big = OccupancyGrid.from_known_map(np.pad(known, 5, constant_values=FREE), 0.1)
    planner = ExplorationPlanner("nearest_frontier", 2, min_frontier_size=3)
    poses = [(0.85, 0.85), (1.05, 0.85)]  # free in both
    assert all(g is not None for g in planner.plan([small, small], poses).values())
    with pytest.raises(ConfigError, match="grids"):
        planner.plan([big, big], poses)
    planner.reset()
    assert all(g is not None for g in planner.plan([big, big], poses).values())
    with pytest.raises(ConfigError, match="messages"):
        planner.plan([big, big], poses, TeamMessages.in_contact([(0.5, 0.5)] * 3))
    with pytest.raises(ConfigError, match=r"messages\.position"):
        TeamMessages(np.zeros((2, 2, 3)), np.zeros((2, 2, 2)), np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="free_threshold"):
        ExplorationPlanner("nearest_frontier", 2, free_threshold=60, occupied_threshold=40)


@pytest.mark.slow
def test_a_team_jammed_together_does_not_deadlock():
    """Regression (office floor 5 000 000, 4 nearest-frontier robots): three robots jammed in a doorway, the
    two with no goal boxed in by teammates as path obstacles and the third giving way to them, waited out the
    600 s cap at 92.6 % coverage. Paths now fall back to going through teammates, and a robot gives way only
    to a teammate under way."""
    from tbde.world.floor_plans import office_map

    seed = 5_000_000
    grid = office_map(seed)
    cfg = SimConfig()
    world = ExplorationWorld(grid, WorldConfig(n_robots=4, robot_radius_m=cfg.planning_radius_m), seed=seed)
    world.reset()
    m = PhysicsEpisode(grid, physics_planner("nearest_frontier", 4, cfg), cfg, world.cells(), seed=seed).run()
    assert m.outcome == "completed" and m.time_s < 120
