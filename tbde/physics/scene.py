"""A MuJoCo scene built from a `GridMap`: static wall boxes and differential-drive robots.

Coordinates: cell (row, col) covers x in [col*res, (col+1)*res] and y in [(H-1-row)*res, (H-row)*res],
so row 0 is the top of the map (largest y), as in an image of a ROS map. `cell_to_xy` and
`xy_to_cell` are the only conversions; everything in `tbde.physics` goes through them.

Geom groups (what the LiDAR's geomgroup filters on): 0 floor, 1 walls, 2 robot chassis,
3 wheels and casters. Each robot's body origin sits on the floor under its chassis centre, x forward.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import mujoco
import numpy as np

from tbde.config import need
from tbde.physics.config import CHASSIS_CLEARANCE_M, WHEEL_HALF_WIDTH_M, RobotConfig
from tbde.world.config import MAX_ROBOTS
from tbde.world.maps import GridMap

__all__ = ["SceneIndex", "WALL_HEIGHT_M", "build_scene", "cell_to_xy", "place_robots", "wall_boxes",
           "xy_to_cell"]

WALL_HEIGHT_M = 0.5
GROUP_FLOOR, GROUP_WALLS, GROUP_ROBOTS, GROUP_WHEELS = 0, 1, 2, 3
# Share of the robot's mass in each wheel and each caster; the chassis carries the rest.
_WHEEL_MASS_SHARE = 0.05
_CASTER_MASS_SHARE = 0.01
# Parked robots wait this far outside the map, 1 m apart, until `place_robots` moves them.
_PARK_OFFSET_M = 1.0


def cell_to_xy(rows, cols, h: int, res: float) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of the centres of cells (rows, cols) of a map with `h` rows of `res` metres."""
    rows = np.asarray(rows, dtype=np.float64)
    cols = np.asarray(cols, dtype=np.float64)
    return (cols + 0.5) * res, (h - 1 - rows + 0.5) * res


def xy_to_cell(x, y, h: int, res: float) -> tuple[np.ndarray, np.ndarray]:
    """The (rows, cols) of the cells holding world points (x, y) (floor; may lie outside the map)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return np.floor(h - y / res).astype(np.int64), np.floor(x / res).astype(np.int64)


def wall_boxes(occupied: np.ndarray) -> np.ndarray:
    """Rectangles (r0, c0, r1, c1), half-open, int64 (k, 4), that tile the True cells exactly.

    Each row's runs of True cells are found with one diff; a run that repeats unchanged on the next
    row extends the rectangle above it. Fewer geoms keep MuJoCo's broad phase cheap.
    """
    occ = np.asarray(occupied)
    need(occ.ndim == 2 and occ.dtype == bool, "occupied", "a 2-D bool array",
         f"shape {occ.shape}, dtype {occ.dtype}")
    h, w = occ.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = occ
    step = np.diff(padded, axis=1)
    r_start, c_start = np.nonzero(step == 1)
    _, c_end = np.nonzero(step == -1)  # row-major order pairs each run's start with its end
    if r_start.size == 0:
        return np.zeros((0, 4), dtype=np.int64)
    # Sort runs by (c0, c1, row): a run continues a rectangle when its predecessor in this order has
    # the same columns and sits on the row just above.
    order = np.lexsort((r_start, c_end, c_start))
    r, c0, c1 = r_start[order], c_start[order], c_end[order]
    cont = np.zeros(r.size, dtype=bool)
    cont[1:] = (c0[1:] == c0[:-1]) & (c1[1:] == c1[:-1]) & (r[1:] == r[:-1] + 1)
    first = np.flatnonzero(~cont)
    last = np.append(first[1:] - 1, r.size - 1)
    boxes = np.stack([r[first], c0[first], r[last] + 1, c1[first]], axis=1).astype(np.int64)
    return boxes[np.lexsort((boxes[:, 1], boxes[:, 0]))]


@dataclass(frozen=True, eq=False)
class SceneIndex:
    """Where each robot and wall lives in the compiled model (ids into MjModel arrays)."""

    n_robots: int
    map_shape: tuple[int, int]
    resolution: float
    body_ids: np.ndarray  # int (n,)
    qpos_adr: np.ndarray  # int (n,): free joint x, y, z, qw, qx, qy, qz
    qvel_adr: np.ndarray  # int (n,): free joint vx, vy, vz (world), wx, wy, wz (body)
    wheel_qvel_adr: np.ndarray  # int (n, 2): left, right hinge
    actuator_ids: np.ndarray  # int (n, 2): left, right velocity servo
    chassis_geom_ids: np.ndarray  # int (n,)
    wall_geom_ids: np.ndarray  # int (k,): the map's boxes, then any border boxes
    boxes: np.ndarray  # int (k_map, 4): the map's wall rectangles, in wall_geom_ids order
    chassis_z: tuple[float, float]  # chassis bottom and top above the floor
    wall_height_m: float

    def robot_poses(self, data: mujoco.MjData) -> np.ndarray:
        """float64 (n, 3): x, y, yaw of every robot (yaw from the free joint's quaternion)."""
        q = data.qpos[self.qpos_adr[:, None] + np.arange(7)]
        w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.stack([q[:, 0], q[:, 1], yaw], axis=1)

    def robot_velocities(self, data: mujoco.MjData) -> np.ndarray:
        """float64 (n, 2): forward speed along the heading (m/s) and yaw rate (rad/s, world z)."""
        q = data.qpos[self.qpos_adr[:, None] + np.arange(3, 7)]
        v = data.qvel[self.qvel_adr[:, None] + np.arange(6)]
        w, x, y, z = q.T
        heading = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)], axis=1)  # body x in world
        forward = np.einsum("ij,ij->i", v[:, :2], heading)
        # The free joint's angular velocity is in the body frame; the world z row of R turns it.
        row_z = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
        yaw_rate = np.einsum("ij,ij->i", v[:, 3:6], row_z)
        return np.stack([forward, yaw_rate], axis=1)


def _f(v: float) -> str:
    return f"{float(v):.6g}"


def _robot_xml(i: int, robot: RobotConfig, park_xy: tuple[float, float]) -> str:
    r, h, rw = robot.radius_m, robot.height_m, robot.wheel_radius_m
    m = robot.mass_kg
    m_wheel, m_caster = _WHEEL_MASS_SHARE * m, _CASTER_MASS_SHARE * m
    m_chassis = m - 2 * m_wheel - 2 * m_caster
    rc = rw / 2  # caster sphere radius
    xc = r - rc - 0.01
    half_b = robot.wheel_base_m / 2
    # Wheels and casters: priority 1 so their own friction / condim win over the floor's; condim 1
    # makes the casters frictionless ball transfers.
    wheel = (f'type="ellipsoid" size="{_f(rw)} {_f(WHEEL_HALF_WIDTH_M)} {_f(rw)}" mass="{_f(m_wheel)}" '
             f'friction="{_f(robot.wheel_friction)} 0.005 0.0001" priority="1" group="{GROUP_WHEELS}"')
    caster = (f'type="sphere" size="{_f(rc)}" mass="{_f(m_caster)}" condim="1" priority="1" '
              f'group="{GROUP_WHEELS}"')
    return f"""
    <body name="robot{i}" pos="{_f(park_xy[0])} {_f(park_xy[1])} 0">
      <freejoint name="robot{i}_root"/>
      <geom name="robot{i}_chassis" type="cylinder" size="{_f(r)} {_f(h / 2)}"
            pos="0 0 {_f(CHASSIS_CLEARANCE_M + h / 2)}" mass="{_f(m_chassis)}" group="{GROUP_ROBOTS}"
            rgba="0.2 0.4 0.9 1"/>
      <geom name="robot{i}_caster_front" {caster} pos="{_f(xc)} 0 {_f(rc)}"/>
      <geom name="robot{i}_caster_back" {caster} pos="{_f(-xc)} 0 {_f(rc)}"/>
      <body name="robot{i}_left_wheel" pos="0 {_f(half_b)} {_f(rw)}">
        <joint name="robot{i}_left" type="hinge" axis="0 1 0" damping="1e-4"/>
        <geom name="robot{i}_left_wheel" {wheel}/>
      </body>
      <body name="robot{i}_right_wheel" pos="0 {_f(-half_b)} {_f(rw)}">
        <joint name="robot{i}_right" type="hinge" axis="0 1 0" damping="1e-4"/>
        <geom name="robot{i}_right_wheel" {wheel}/>
      </body>
    </body>"""


def _box_xml(name: str, x0: float, x1: float, y0: float, y1: float) -> str:
    return (f'    <geom name="{name}" type="box" pos="{_f((x0 + x1) / 2)} {_f((y0 + y1) / 2)} '
            f'{_f(WALL_HEIGHT_M / 2)}" size="{_f((x1 - x0) / 2)} {_f((y1 - y0) / 2)} '
            f'{_f(WALL_HEIGHT_M / 2)}" group="{GROUP_WALLS}" rgba="0.5 0.5 0.5 1"/>')


def _border_xml(occ: np.ndarray, res: float) -> dict[str, str]:
    """One-cell frames just outside each map edge that has a free cell, so robots cannot leave."""
    h, w = occ.shape
    wx, wy = w * res, h * res
    sides = {  # name: (edge cells, x0, x1, y0, y1)
        "border_top": (occ[0, :], -res, wx + res, wy, wy + res),
        "border_bottom": (occ[-1, :], -res, wx + res, -res, 0.0),
        "border_left": (occ[:, 0], -res, 0.0, 0.0, wy),
        "border_right": (occ[:, -1], wx, wx + res, 0.0, wy),
    }
    return {name: _box_xml(name, *ext) for name, (edge, *ext) in sides.items() if not edge.all()}


def build_scene(grid: GridMap, n_robots: int, robot: RobotConfig,
                timestep_s: float = 0.01) -> tuple[mujoco.MjModel, SceneIndex]:
    """Compile the MuJoCo model of `grid` with `n_robots` robots parked outside the map.

    The robots wait in a row below the map's lower-left corner; call `place_robots` to put them in.
    """
    need(isinstance(grid, GridMap), "map", "a tbde.world.GridMap", type(grid).__name__)
    need(isinstance(n_robots, numbers.Integral) and not isinstance(n_robots, bool)
         and 1 <= n_robots <= MAX_ROBOTS, "n_robots", f"an integer in 1..{MAX_ROBOTS}", n_robots)
    need(isinstance(robot, RobotConfig), "robot", "a RobotConfig", type(robot).__name__)
    need(isinstance(timestep_s, numbers.Real) and 0 < timestep_s <= 0.05, "timestep_s", "in (0, 0.05]",
         timestep_s)
    occ = np.asarray(grid.occupied, dtype=bool)
    need(not occ.all(), "map", "a map with at least one free cell", f"{grid.name!r} fully occupied")
    h, w = occ.shape
    res = grid.resolution
    boxes = wall_boxes(occ)
    walls = []
    for k, (r0, c0, r1, c1) in enumerate(boxes.tolist()):
        walls.append(_box_xml(f"wall{k}", c0 * res, c1 * res, (h - r1) * res, (h - r0) * res))
    border = _border_xml(occ, res)
    walls += border.values()
    park = [(-_PARK_OFFSET_M - i * _PARK_OFFSET_M, -_PARK_OFFSET_M) for i in range(n_robots)]
    robots = "".join(_robot_xml(i, robot, park[i]) for i in range(n_robots))
    # Velocity servo gain: the torque saturates at 5 % of the top wheel speed in error, so the torque
    # limit (not the gain) sets the acceleration; implicitfast keeps this stiff servo stable.
    kv = robot.torque_limit_nm / (0.05 * robot.max_wheel_speed_rps)
    ctrl = 1.2 * robot.max_wheel_speed_rps
    servo = (f'kv="{_f(kv)}" ctrlrange="{_f(-ctrl)} {_f(ctrl)}" '
             f'forcerange="{_f(-robot.torque_limit_nm)} {_f(robot.torque_limit_nm)}"')
    actuators = "".join(
        f'\n    <velocity name="robot{i}_{side}" joint="robot{i}_{side}" {servo}/>'
        for i in range(n_robots) for side in ("left", "right"))
    xml = f"""<mujoco model="tbde_{grid.name}">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>
  <option timestep="{_f(timestep_s)}" integrator="implicitfast"/>
  <visual><global offwidth="1280" offheight="1280"/></visual>
  <worldbody>
    <light pos="{_f(w * res / 2)} {_f(h * res / 2)} 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" group="{GROUP_FLOOR}" rgba="0.9 0.9 0.9 1"/>
{chr(10).join(walls)}{robots}
  </worldbody>
  <actuator>{actuators}
  </actuator>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    return model, _index(model, grid, n_robots, robot, boxes, list(border))


def _index(model: mujoco.MjModel, grid: GridMap, n: int, robot: RobotConfig, boxes: np.ndarray,
           border: list[str]) -> SceneIndex:
    def ids(kind: mujoco.mjtObj, names: list[str]) -> np.ndarray:
        return np.array([mujoco.mj_name2id(model, kind, s) for s in names], dtype=np.int64)

    obj = mujoco.mjtObj
    wall_names = [f"wall{k}" for k in range(len(boxes))] + border
    joints = ids(obj.mjOBJ_JOINT, [f"robot{i}_root" for i in range(n)])
    wheels = ids(obj.mjOBJ_JOINT, [f"robot{i}_{s}" for i in range(n) for s in ("left", "right")])
    return SceneIndex(
        n_robots=n, map_shape=grid.shape, resolution=grid.resolution,
        body_ids=ids(obj.mjOBJ_BODY, [f"robot{i}" for i in range(n)]),
        qpos_adr=model.jnt_qposadr[joints].astype(np.int64),
        qvel_adr=model.jnt_dofadr[joints].astype(np.int64),
        wheel_qvel_adr=model.jnt_dofadr[wheels].astype(np.int64).reshape(n, 2),
        actuator_ids=ids(obj.mjOBJ_ACTUATOR, [f"robot{i}_{s}" for i in range(n)
                                              for s in ("left", "right")]).reshape(n, 2),
        chassis_geom_ids=ids(obj.mjOBJ_GEOM, [f"robot{i}_chassis" for i in range(n)]),
        wall_geom_ids=ids(obj.mjOBJ_GEOM, wall_names),
        boxes=boxes,
        chassis_z=(CHASSIS_CLEARANCE_M, CHASSIS_CLEARANCE_M + robot.height_m),
        wall_height_m=WALL_HEIGHT_M,
    )


def place_robots(model: mujoco.MjModel, data: mujoco.MjData, index: SceneIndex, poses) -> None:
    """Put every robot at its (x, y, yaw) with its wheels on the floor, at rest, then `mj_forward`."""
    p = np.asarray(poses, dtype=np.float64)
    need(p.shape == (index.n_robots, 3), "poses", f"an array of shape ({index.n_robots}, 3) of x, y, yaw",
         f"shape {p.shape}")
    need(bool(np.isfinite(p).all()), "poses", "finite numbers", p.tolist())
    adr = index.qpos_adr
    data.qpos[adr] = p[:, 0]
    data.qpos[adr + 1] = p[:, 1]
    data.qpos[adr + 2] = 0.0  # the body origin is the floor contact height
    data.qpos[adr + 3] = np.cos(p[:, 2] / 2)
    data.qpos[adr + 4] = 0.0
    data.qpos[adr + 5] = 0.0
    data.qpos[adr + 6] = np.sin(p[:, 2] / 2)
    data.qvel[index.qvel_adr[:, None] + np.arange(6)] = 0.0
    data.qvel[index.wheel_qvel_adr] = 0.0
    data.qacc_warmstart[:] = 0.0
    mujoco.mj_forward(model, data)
