"""The cases of bench/fuzz.py: each drawn from one seed, as plain JSON-able values, and the maps they name.

Maps: the paper's generator, noise (blobs or salt and pepper, with or without an outer wall), rooms with
1-cell walls and doors of 1..n cells (often narrower than a robot, some rooms closed), the office and
corridor floor plans, or one of the first three written as a PNG (8/16-bit, grey/BGR/BGRA), PGM or ROS
yaml and loaded through `tbde.world.map_files.load_map`.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

CLASSICAL = ("nearest_frontier", "next_best_view", "planning_based", "coordinated_utility", "assignment",
             "random_frontier")
LEARNED = ("tbde_net", "dme_drl")
MAP_KINDS = ("paper", "noise", "rooms", "floor_plan", "image")
MAP_WEIGHTS = (0.25, 0.15, 0.3, 0.08, 0.22)


# ------------------------------------------------------------------------------------------ drawing a case
def _u(rng, lo, hi, digits=3) -> float:
    return round(float(rng.uniform(lo, hi)), digits)


def draw_case(seed: int, learned_share: float = 0.12) -> dict:
    """Everything about episode `seed`, as plain JSON-able values (the CSV and --replay show it)."""
    rng = np.random.default_rng(seed)
    learned = rng.random() < learned_share
    method = str(rng.choice(LEARNED if learned else CLASSICAL))
    # The learned policies need 16 x 16 cells or more; at ~50 ms a decision they get the smaller maps.
    map_spec = _draw_map(rng, min_side=16 if learned else 8, max_side=100 if learned else 222)
    extent_m = max(map_spec["size"]) * map_spec["resolution"]
    return {"seed": int(seed), "map": map_spec, "config": _draw_config(rng, extent_m, map_spec["resolution"]),
            "method": {"name": method, "params": _draw_params(rng, method)},
            "world_seed": int(rng.integers(2**31))}


def _side(rng, lo, hi) -> int:
    return int(rng.integers(lo, hi + 1)) if rng.random() < 0.8 else int(rng.integers(lo, max(lo, 40) + 1))


def _draw_map(rng, min_side: int, max_side: int) -> dict:
    kind = str(rng.choice(MAP_KINDS, p=MAP_WEIGHTS))
    hi = max_side if rng.random() < 0.05 else min(max_side, 120)
    spec = {"kind": kind, "seed": int(rng.integers(2**31)),
            "resolution": float(rng.choice([0.05, 0.1, 0.1, 0.1, 0.15, 0.2]))}
    if kind == "floor_plan":  # the whole 222 x 222 plan, or a window of it closed by a wall
        whole = rng.random() < 0.1 and max_side >= 222
        size = [222, 222] if whole else [_side(rng, max(min_side, 20), hi), _side(rng, max(min_side, 20), hi)]
        spec.update(plan=str(rng.choice(["office", "corridors"])), resolution=0.1, size=size,
                    corner=[int(rng.integers(0, 223 - size[0])), int(rng.integers(0, 223 - size[1]))])
        return spec
    if kind == "image":
        spec["pattern"] = str(rng.choice(["paper", "noise", "rooms"]))
        spec["format"] = str(rng.choice(["png", "pgm", "yaml", "png16", "png_rgba", "png_rgb"]))
        spec["negate"] = bool(rng.random() < 0.3) and spec["format"] != "yaml"
        spec["unknown"] = _u(rng, 0.0, 0.05)  # share of unknown (grey) pixels: obstacles once loaded
    pattern = spec.get("pattern", kind)
    if pattern == "paper":
        side = _side(rng, max(16, min_side), hi)
        spec["size"] = [side, side]
        few = 3 * max(1, side // 40) ** 2 + 3  # more would bury small maps
        spec["n_obstacles"] = None if rng.random() < 0.5 else int(rng.integers(0, few))
    else:
        spec["size"] = [_side(rng, min_side, hi), _side(rng, min_side, hi)]
    if pattern == "noise":
        spec.update(density=_u(rng, 0.0, 0.45), blur=_u(rng, 0.0, 4.0), wall=bool(rng.random() < 0.6))
    if pattern == "rooms":
        spec.update(room=[int(rng.integers(4, 12)), int(rng.integers(12, 40))],
                    gap=[1, int(rng.integers(1, 9))], door_p=_u(rng, 0.5, 1.0), wall=bool(rng.random() < 0.8))
    return spec


def _draw_config(rng, extent_m: float, resolution: float) -> dict:
    """A valid WorldConfig's fields; the ranges follow the map's extent so most episodes have work to do.
    The world refuses a robot that moves more than a cell per tick or a LiDAR that does not reach 1.42
    cells past twice the robot's radius (fuzz findings): those two are brought into range after the draws."""
    r = rng.random
    reward = {"kind": str(rng.choice(["paper", "time"])), "new_area": _u(rng, 0, 2),
              "repeat_area": _u(rng, 0, 2), "time": _u(rng, 0, 2), "decision": _u(rng, 0, 2),
              "completion": _u(rng, 0, 200), "shaping": _u(rng, 0, 100),
              "shaping_gamma": _u(rng, 0.9, 1.0, 4) or 1.0}
    far = np.log(max(1.5, 0.7 * extent_m))
    config = {
        "n_robots": int(rng.integers(1, 9)),
        "sensor_range_m": _u(rng, 0.3, 1.0) if r() < 0.35 else round(float(np.exp(rng.uniform(0, far))), 3),
        "comm_range_m": math.inf if r() < 0.3 else (0.0 if r() < 0.1 else _u(rng, 0.1, extent_m) or 0.1),
        "speed_mps": _u(rng, 0.1, 2.5) or 0.1,
        "robot_radius_m": 0.0 if r() < 0.15 else _u(rng, 0.0, 0.35),
        "start_spread_m": None if r() < 0.3 else _u(rng, 0.3, extent_m) or 0.3,
        "dt_s": float(rng.choice([0.1, 0.1, 0.05, 0.2])) if r() < 0.5 else _u(rng, 0.02, 0.5) or 0.02,
        "max_time_s": None if r() < 0.4 else _u(rng, 2, 150),
        "completion_coverage": None if r() < 0.25 else (0.99 if r() < 0.4 else _u(rng, 0.5, 1.0) or 1.0),
        "frontier_pipeline": str(rng.choice(["robust", "paper"])),
        "min_frontier_size": 10 if r() < 0.4 else int(rng.integers(1, 41)),
        "reward": reward,
    }
    config["speed_mps"] = min(config["speed_mps"], math.floor(1000 * resolution / config["dt_s"]) / 1000)
    least = 2 * config["robot_radius_m"] + 1.5 * resolution
    config["sensor_range_m"] = max(config["sensor_range_m"], math.ceil(1000 * least) / 1000)
    return config


def _draw_params(rng, method: str) -> dict:
    coarse = int(rng.integers(1, 5))
    maybe_m = None if rng.random() < 0.5 else _u(rng, 0.5, 10)
    return {
        "nearest_frontier": {},
        "random_frontier": {"seed": int(rng.integers(1000))},
        "next_best_view": {"lam": _u(rng, 0, 2), "team_weight": _u(rng, 0, 1), "team_radius_m": maybe_m,
                           "team_memory_s": _u(rng, 1, 60), "gain_coarse": coarse},
        "planning_based": {"gamma": _u(rng, 0.5, 1) or 1.0, "cost_per_s": _u(rng, 0, 8),
                           "interaction": _u(rng, 0, 1), "radius_m": maybe_m, "stay_s": _u(rng, 1, 20),
                           "predict": str(rng.choice(["line", "path"])), "gain_coarse": coarse},
        "coordinated_utility": {"beta": _u(rng, 0, 2), "max_range_m": maybe_m,
                                "discount": str(rng.choice(["subtract", "multiply"]))},
        "assignment": {"utility": str(rng.choice(["gain", "cluster"])), "weight": _u(rng, 0, 1),
                       "gain_coarse": coarse},
        "tbde_net": {"greedy": bool(rng.random() < 0.8)},
        "dme_drl": {"greedy": bool(rng.random() < 0.8)},
    }[method]


# ------------------------------------------------------------------------------------------ building maps
def _noise(rng, h, w, density, blur, wall) -> np.ndarray:
    import cv2

    field = rng.random((h, w))
    if blur > 0.3:
        field = cv2.GaussianBlur(field, (0, 0), blur)
    occ = field < np.quantile(field, density) if density > 0 else np.zeros((h, w), bool)
    if wall:
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def _rooms(rng, h, w, room, gap, door_p, wall) -> np.ndarray:
    """1-cell walls on a random grid of rooms; each wall between two crossings has a door of 1..gap cells
    (narrower than a robot often) with probability door_p, so some rooms are closed."""
    occ = np.zeros((h, w), dtype=bool)

    def lines(n):
        out, x = [0], 0
        while True:
            x += int(rng.integers(room[0], room[1] + 1))
            if x >= n - 2:
                return [*out, n - 1]
            out.append(x)

    rows, cols = lines(h), lines(w)
    for r in rows:
        occ[r, :] = True
    for c in cols:
        occ[:, c] = True
    for fixed, others, horizontal in ((rows, cols, True), (cols, rows, False)):
        for f in fixed[1:-1]:
            for a, b in zip(others[:-1], others[1:], strict=True):
                if b - a > 1 and rng.random() < door_p:
                    g = int(rng.integers(gap[0], gap[1] + 1))
                    s = int(rng.integers(a + 1, max(a + 2, b - g + 1)))
                    if horizontal:
                        occ[f, s:min(s + g, b)] = False
                    else:
                        occ[s:min(s + g, b), f] = False
    if not wall:
        occ[0, 1:-1] = occ[-1, 1:-1] = False
        occ[1:-1, 0] = occ[1:-1, -1] = False
    return occ


def build_map(spec: dict, tmp: str | None = None):
    """The GridMap of a map spec; "image" writes the map to a file in `tmp` and loads it back. Returns
    (grid, problem): problem names an imported map that differs from what was written (else None)."""
    from tbde.world.floor_plans import corridor_plan, office_plan
    from tbde.world.maps import GridMap, random_map

    rng = np.random.default_rng(spec["seed"])
    kind, res = spec["kind"], spec["resolution"]
    if kind == "floor_plan":
        plan = (office_plan if spec["plan"] == "office" else corridor_plan)(rng)
        (r0, c0), (h, w) = spec["corner"], spec["size"]
        occ = plan[r0:r0 + h, c0:c0 + w].copy()
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
        return GridMap(occ, 0.1, name=f"fuzz-{spec['plan']}"), None
    pattern = spec.get("pattern", kind)
    h, w = spec["size"]
    if pattern == "paper":
        occ = random_map(spec["seed"], size=h, resolution=res, n_obstacles=spec["n_obstacles"]).occupied
    elif pattern == "noise":
        occ = _noise(rng, h, w, spec["density"], spec["blur"], spec["wall"])
    else:
        occ = _rooms(rng, h, w, spec["room"], spec["gap"], spec["door_p"], spec["wall"])
    if kind != "image":
        return GridMap(occ, res, name=f"fuzz-{kind}"), None
    return _import(occ, spec, rng, tmp)


def _import(occ: np.ndarray, spec: dict, rng, tmp: str):
    import cv2

    from tbde.world.map_files import load_map, save_map
    from tbde.world.maps import GridMap

    fmt, res, folder = spec["format"], spec["resolution"], pathlib.Path(tmp)
    unknown = rng.random(occ.shape) < spec["unknown"]
    expected = occ | unknown  # unknown pixels are obstacles in the ground truth
    if expected.all():
        expected[occ.shape[0] // 2, occ.shape[1] // 2] = unknown[occ.shape[0] // 2, occ.shape[1] // 2] = False
    if fmt == "yaml":
        grid = load_map(save_map(GridMap(expected, res, name="x"), folder / "map.yaml"))
    else:
        img = np.where(expected, rng.integers(0, 40, occ.shape), rng.integers(250, 256, occ.shape))
        img = np.where(unknown, 150, img).astype(np.uint8)  # p = 0.41: neither free nor occupied
        if spec["negate"]:
            img = 255 - img
        if fmt == "png16":
            img = img.astype(np.uint16) * 257
        elif fmt == "png_rgb":
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        elif fmt == "png_rgba":  # a few fully transparent pixels (unknown) over free ones
            clear = (rng.random(occ.shape) < 0.01) & ~expected
            expected |= clear
            img = np.dstack([img, img, img, np.where(clear, 0, 255).astype(np.uint8)])
        path = folder / ("map.pgm" if fmt == "pgm" else "map.png")
        if not cv2.imwrite(str(path), img):
            raise OSError(f"cannot write {path}")
        grid = load_map(path, resolution=res, negate=spec["negate"])
    same = grid.shape == expected.shape and bool((grid.occupied == expected).all()) and grid.resolution == res
    return grid, None if same else f"{fmt} import differs from the written map"
