"""A minimal numba exploration prototype: the yardstick of `sim_speed.py --prototype`.

What a quick, self-contained simulator of the same task looks like when every episode runs inside one
compiled function. It shares with the world only what makes the two comparable: the map
(`random_map`), the team's start cells and the free space its coverage counts (both read off an
`ExplorationWorld` reset with the same seed), the time cap, the speed and tick (1 m/s, 0.1 s), the
robot radius, the LiDAR's range and resolution (one map cell) and the completion rule (99 % of that
free space known, or nothing reachable left to explore). Communication is unlimited: the team shares
one map.

Everything else is the simplest thing that works, as in a prototype:

* the LiDAR casts one ray per cell of arc at full range, each sampled every half cell and stopped by
  the first obstacle (not the world's exact visibility, which also sees every cell between rays);
* a robot fits where a known free cell has no known obstacle within its radius (an inflation count
  kept up to date as obstacles are found);
* nearest frontier: a breadth-first search (8-connected, unit steps, no squeezing past two blocked
  cells) from the robot over the cells it fits in, to the first cell next to a frontier cell (known
  free, unknown 4-neighbour) whose 8-connected cluster has at least `min_frontier_size` cells; the
  robot drives the search's path, and chooses again when it gets there, when no frontier is left
  next to its goal or when a new obstacle blocks its next cell. A goal reached but not cleared marks
  its frontier dead.

    .venv/bin/python bench/prototype_world.py --episodes 5    # s/episode on 222 x 222, 4 m LiDAR
"""

# ruff: noqa: E402  (the thread limits must be set before numpy, numba and cv2 are imported)
import os

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse
import json
import math
import time

import numpy as np
from numba import njit

from tbde.world.config import WorldConfig
from tbde.world.maps import random_map
from tbde.world.world import ExplorationWorld

UNKNOWN, OBSTACLE, FREE = 0, 100, 200
DR8 = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
DC8 = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


def ray_offsets(radius_cells: float) -> np.ndarray:
    """int64 (rays, steps, 2): the cells each ray passes, sampled every half cell, -9999 padded."""
    n_rays = max(8, int(math.ceil(2 * math.pi * radius_cells)))
    steps = int(2 * radius_cells) + 1
    out = np.full((n_rays, steps, 2), -9999, dtype=np.int64)
    for k in range(n_rays):
        a = 2 * math.pi * k / n_rays
        last, j = None, 0
        for s in range(steps):
            cell = (int(round(0.5 * s * math.sin(a))), int(round(0.5 * s * math.cos(a))))
            if cell != last:
                out[k, j] = cell
                last, j = cell, j + 1
    return out


@njit(cache=True)
def refresh_front(known, dead, front, q, h, w):
    """Recompute the frontier flag (known free, not dead, an unknown 4-neighbour) of q."""
    r, c = q // w, q % w
    front[q] = known[q] == FREE and dead[q] == 0 and (
        (r > 0 and known[q - w] == UNKNOWN) or (r < h - 1 and known[q + w] == UNKNOWN)
        or (c > 0 and known[q - 1] == UNKNOWN) or (c < w - 1 and known[q + 1] == UNKNOWN))


@njit(cache=True)
def scan(truth, counted, known, dead, front, inflated, disk, rays, r0, c0, h, w):
    """Cast every ray from (r0, c0) into the flat maps; returns how many counted free cells became known."""
    new_free = 0
    for k in range(rays.shape[0]):
        for s in range(rays.shape[1]):
            if rays[k, s, 0] == -9999:
                break
            r, c = r0 + rays[k, s, 0], c0 + rays[k, s, 1]
            if r < 0 or c < 0 or r >= h or c >= w:
                break
            q = r * w + c
            if known[q] == UNKNOWN:
                if truth[q]:
                    known[q] = OBSTACLE
                    for d in range(disk.shape[0]):  # inflate the new obstacle
                        rr, cc = r + disk[d, 0], c + disk[d, 1]
                        if 0 <= rr < h and 0 <= cc < w:
                            inflated[rr * w + cc] += 1
                else:
                    known[q] = FREE
                    new_free += counted[q]
                for v in (q, q - w, q + w, q - 1, q + 1):
                    if 0 <= v < h * w and abs(v % w - c) <= 1:
                        refresh_front(known, dead, front, v, h, w)
            if truth[q]:
                break
    return new_free


@njit(cache=True)
def live_cluster(front, q0, min_size, queue, mark, stamp, h, w):
    """True if frontier cell q0 lies in an 8-connected cluster of >= min_size frontier cells."""
    queue[0] = q0
    mark[q0] = stamp
    head, tail = 0, 1
    while head < tail and tail < min_size:
        u = queue[head]
        head += 1
        ur, uc = u // w, u % w
        for vr in range(max(ur - 1, 0), min(ur + 2, h)):
            for vc in range(max(uc - 1, 0), min(uc + 2, w)):
                v = vr * w + vc
                if front[v] and mark[v] != stamp:
                    mark[v] = stamp
                    queue[tail] = v
                    tail += 1
    return tail >= min_size


@njit(cache=True)
def near_front(front, q, h, w):
    """A frontier cell in the 3 x 3 block around q (the goal is still worth going to)."""
    r, c = q // w, q % w
    for rr in range(max(r - 1, 0), min(r + 2, h)):
        for cc in range(max(c - 1, 0), min(c + 2, w)):
            if front[rr * w + cc]:
                return True
    return False


@njit(cache=True)
def nearest_frontier(known, front, inflated, start, min_size, parent, seen, queue, mark, stamp, path, h, w):
    """BFS from `start` to the nearest cell beside a live frontier cluster; writes the path into
    `path` (start first) and returns its length, 0 if there is none."""
    seen[:] = 0
    seen[start] = 1
    parent[start] = -1
    queue[0] = start
    head, tail = 0, 1
    cq = np.empty(min_size + 1, dtype=np.int64)
    while head < tail:
        u = queue[head]
        head += 1
        ur, uc = u // w, u % w
        for vr in range(max(ur - 1, 0), min(ur + 2, h)):
            for vc in range(max(uc - 1, 0), min(uc + 2, w)):
                v = vr * w + vc
                if front[v] and mark[v] != stamp and live_cluster(front, v, min_size, cq, mark, stamp, h, w):
                    n = 0
                    while u >= 0:
                        path[n] = u
                        n += 1
                        u = parent[u]
                    path[:n] = path[:n][::-1].copy()
                    return n
        for k in range(8):  # straight steps first: of the paths with the fewest steps, the shorter
            vr, vc = ur + DR8[k], uc + DC8[k]
            if vr < 0 or vc < 0 or vr >= h or vc >= w:
                continue
            v = vr * w + vc
            if seen[v] or known[v] != FREE or inflated[v]:
                continue
            if k >= 4:  # no squeezing diagonally between two blocked cells
                a, b = ur * w + vc, vr * w + uc
                if (known[a] != FREE or inflated[a]) and (known[b] != FREE or inflated[b]):
                    continue
            seen[v] = 1
            parent[v] = u
            queue[tail] = v
            tail += 1
    return 0


@njit(cache=True)
def episode(truth, counted, starts, rays, disk, min_size, max_ticks, need, h, w):
    """Run one episode on flat maps; returns (ticks, known counted free cells, decisions)."""
    n = starts.size
    size = h * w
    known = np.zeros(size, dtype=np.uint8)
    dead = np.zeros(size, dtype=np.uint8)
    front = np.zeros(size, dtype=np.uint8)
    inflated = np.zeros(size, dtype=np.int32)
    parent = np.empty(size, dtype=np.int64)
    seen = np.zeros(size, dtype=np.uint8)
    mark = np.zeros(size, dtype=np.int64)
    queue = np.empty(size, dtype=np.int64)
    paths = np.empty((n, size), dtype=np.int64)
    plen = np.zeros(n, dtype=np.int64)
    pidx = np.zeros(n, dtype=np.int64)
    prog = np.zeros(n)
    pos = starts.copy()
    active = np.zeros(n, dtype=np.bool_)
    covered = decisions = stamp = 0
    for i in range(n):
        covered += scan(truth, counted, known, dead, front, inflated, disk, rays, pos[i] // w, pos[i] % w,
                        h, w)
    for tick in range(max_ticks + 1):
        if covered >= need or tick == max_ticks:
            return tick, covered, decisions
        for i in range(n):  # choose goals
            if not active[i]:
                stamp += 1
                m = nearest_frontier(known, front, inflated, pos[i], min_size, parent, seen, queue, mark,
                                     stamp, paths[i], h, w)
                if m > 0:
                    active[i] = True
                    plen[i], pidx[i], prog[i] = m, 0, 0.0
                    decisions += 1
        if not active.any():
            return tick, covered, decisions  # nothing reachable left to explore
        for i in range(n):  # move one tick, then scan
            if not active[i]:
                continue
            left = 1.0
            while left > 1e-12 and pidx[i] < plen[i] - 1:
                a, b = paths[i, pidx[i]], paths[i, pidx[i] + 1]
                seg = 1.0 if (a // w == b // w or a % w == b % w) else math.sqrt(2.0)
                if left >= seg - prog[i] - 1e-12:
                    left -= seg - prog[i]
                    pidx[i] += 1
                    prog[i] = 0.0
                else:
                    prog[i] += left
                    left = 0.0
            k = pidx[i]
            pos[i] = paths[i, k + 1] if k + 1 < plen[i] and 2 * prog[i] >= 1.0 else paths[i, k]
            covered += scan(truth, counted, known, dead, front, inflated, disk, rays, pos[i] // w, pos[i] % w,
                            h, w)
        for i in range(n):  # goals that were reached, cleared or blocked
            if not active[i]:
                continue
            goal = paths[i, plen[i] - 1]
            if pidx[i] >= plen[i] - 1:
                active[i] = False
                if near_front(front, goal, h, w):  # reached but not cleared: never come back
                    gr, gc = goal // w, goal % w
                    for rr in range(max(gr - 2, 0), min(gr + 3, h)):
                        for cc in range(max(gc - 2, 0), min(gc + 3, w)):
                            if front[rr * w + cc]:
                                dead[rr * w + cc] = 1
                                front[rr * w + cc] = 0
            elif not near_front(front, goal, h, w) or inflated[paths[i, pidx[i] + 1]]:
                active[i] = False
    return max_ticks, covered, decisions


def starts_and_space(size: int, seed: int, config: WorldConfig):
    """The map, the world's start cells and counted free space for this seed, and the world's time cap."""
    grid = random_map(seed, size=size)
    world = ExplorationWorld(grid, config, seed=seed)
    world.reset(seed=seed)
    cells = world.cells()
    starts = (cells[:, 0] * world.w + cells[:, 1]).astype(np.int64)
    return grid, starts, np.ascontiguousarray(world._reachable, dtype=np.uint8), world.max_time_s


def run(size: int, seed: int, config: WorldConfig) -> dict:
    """One prototype episode on the world's map, starts and coverage space of `seed`."""
    grid, starts, counted, cap_s = starts_and_space(size, seed, config)
    truth = np.ascontiguousarray(grid.occupied, dtype=np.uint8).ravel()
    radius = config.robot_radius_m / grid.resolution
    r = int(math.floor(radius))
    disk = np.array([(a, b) for a in range(-r, r + 1) for b in range(-r, r + 1)
                     if a * a + b * b <= radius**2], dtype=np.int64)
    rays = ray_offsets(config.sensor_range_m / grid.resolution)
    need = int(math.ceil(config.completion_coverage * counted.sum() - 1e-9))
    max_ticks = int(math.floor(cap_s / config.dt_s + 1e-9))
    t0, c0 = time.perf_counter(), time.process_time()
    h, w = grid.shape
    ticks, covered, decisions = episode(truth, counted.ravel(), starts, rays, disk, config.min_frontier_size,
                                        max_ticks, need, h, w)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"wall": wall, "cpu": cpu, "sim": ticks * config.dt_s, "coverage": float(covered / counted.sum()),
            "decisions": int(decisions)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--size", type=int, default=222)
    ap.add_argument("--sensor-range", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=10_000)
    args = ap.parse_args()
    config = WorldConfig(n_robots=2, comm_range_m=math.inf, sensor_range_m=args.sensor_range)
    run(args.size, args.seed - 1, config)  # compile
    runs = [run(args.size, args.seed + i, config) for i in range(args.episodes)]
    print(json.dumps({"wall_s_median": float(np.median([r["wall"] for r in runs])),
                      "cpu_s_median": float(np.median([r["cpu"] for r in runs])), "runs": runs}))


if __name__ == "__main__":
    main()
