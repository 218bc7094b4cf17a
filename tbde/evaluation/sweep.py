"""A resumable sweep of exploration episodes: methods x team sizes x comm ranges x maps x runs.

Every method sees the same maps and, for a given (map, run, team size), the same start
positions: the world's seed depends on those three only (a paired comparison). Episodes run in
this process, a process pool or as Ray tasks (tbde.evaluation.launch); each finished episode is
appended to results.csv (and its progress curve to curves.csv) at once, so an interrupted sweep,
even one killed with ``kill -9``, continues where it stopped, nothing done twice
(tbde.evaluation.store). At the end both files are rewritten in the sweep's task order.

A folder resumes only the sweep it holds: ``sweep.json`` records its settings and the contents of its inputs
(the sha256 of every map's grid and of every checkpoint file a method loads). Rows whose map or checkpoint has
changed since they ran are never mixed with new ones: the run is refused, naming what changed.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache

import numpy as np

from tbde.config import RayConfig
from tbde.evaluation.anchors import ANCHOR_COLUMNS, world_anchor_metrics
from tbde.evaluation.resumable import Ledger, run_resumable
from tbde.evaluation.store import Columns, SweepError
from tbde.methods.episode import run_episode
from tbde.world.config import WorldConfig
from tbde.world.floor_plans import office_map
from tbde.world.map_families import FAMILIES, MIN_SIZE, family_map
from tbde.world.map_files import MAP_FORMATS, format_suffixes, load_map
from tbde.world.maps import GridMap, MapError, random_map
from tbde.world.world import ExplorationWorld, PlacementError

RESULT_COLUMNS = Columns([
    "method",
    "team_size",
    "comm_range_m",
    "map_id",
    "run",
    "seed",
    "time_s",
    "distance_m",
    *ANCHOR_COLUMNS,  # the anchors' distances (tbde.evaluation.anchors): nan where a file predates them
    "coverage",
    "completed",
    "exhausted",  # ended with nothing reachable left to see but the completion rule unmet (issue 14)
    "truncated",
    "decisions",
    "overlap",
    "wall_s",
], {**dict.fromkeys(("team_size", "run", "seed", "completed", "exhausted", "truncated", "decisions"), int),
    **dict.fromkeys(("comm_range_m", "time_s", "distance_m", *ANCHOR_COLUMNS, "coverage", "overlap",
                     "wall_s"), float)}, added=ANCHOR_COLUMNS)
CURVE_COLUMNS = Columns(
    ["method", "team_size", "comm_range_m", "map_id", "run", "t_s", "explored"],
    {"team_size": int, "run": int, "comm_range_m": float, "t_s": float, "explored": float},
)
CURVE_STEP_S = 0.5  # progress curves are stored at this resolution
MAP_SUFFIXES = format_suffixes("auto")  # images, ROS yaml and HouseExpo json


@dataclass(frozen=True)
class MapSource:
    """Random maps by seed (paper 5.1), generated office floor plans by seed, a map family's maps by seed, or
    the map files of a folder."""

    kind: str  # "random" | "office" | "family" | "folder"
    ids: tuple[str, ...]  # map ids: str(seed) or file names
    folder: str | None = None
    size: int = 222
    map_format: str = "auto"  # a folder's files: `load_map`'s format
    family: str = ""  # kind "family": its name in `tbde.world.map_families.FAMILIES`
    pool: int | None = None  # format "dungeon": image pixels per cell side (None: the loader's default, 2)

    def load(self, map_id: str) -> GridMap:
        # a map file written anew is loaded anew (the cache would serve the old grid to this process)
        stamp = _stamp(pathlib.Path(self.folder) / map_id) if self.kind == "folder" else ()
        return _load_map(self.kind, self.folder, self.size, map_id, stamp, self.map_format, self.family,
                         self.pool)


def _stamp(path: pathlib.Path) -> tuple:
    """What changes when a map file is written: its (and for a ROS yaml, its image's) time, size, inode."""
    files = [path]
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            import yaml

            image = pathlib.Path(str(yaml.safe_load(path.read_text())["image"]))
            files.append(image if image.is_absolute() else path.parent / image)
        except Exception:  # a malformed yaml is reported when it is loaded
            pass
    stamps = []
    for f in files:
        try:
            st = f.stat()
            stamps.append((str(f), st.st_mtime_ns, st.st_size, st.st_ino))
        except OSError:
            stamps.append((str(f),))
    return tuple(stamps)


@lru_cache(maxsize=256)
def _load_map(kind: str, folder: str | None, size: int, map_id: str, stamp: tuple = (),
              map_format: str = "auto", family: str = "", pool: int | None = None) -> GridMap:
    if kind == "random":
        return random_map(int(map_id), size=size)
    if kind == "office":
        return office_map(int(map_id))
    if kind == "family":
        return family_map(family, int(map_id), size)
    return load_map(pathlib.Path(folder) / map_id, format=map_format, pool=pool)


def random_maps(n_maps: int, first_seed: int, size: int = 222) -> MapSource:
    if n_maps < 1:
        raise SweepError(f"n_maps must be >= 1, got {n_maps}")
    return MapSource("random", tuple(str(first_seed + i) for i in range(n_maps)), size=size)


def office_maps(n_maps: int, first_seed: int) -> MapSource:
    """Generated office floor plans (`tbde.world.floor_plans`), 22.2 m x 22.2 m."""
    if n_maps < 1:
        raise SweepError(f"n_maps must be >= 1, got {n_maps}")
    return MapSource("office", tuple(str(first_seed + i) for i in range(n_maps)))


def family_maps(family: str, n_maps: int, first_seed: int, size: int = 222) -> MapSource:
    """Generated maps of one map family (`tbde.world.map_families`): seeds ``first_seed`` on."""
    if family not in FAMILIES:
        raise SweepError(f"maps=family:<name> needs one of {sorted(FAMILIES)}, got {family!r}")
    if size < MIN_SIZE[family]:
        raise SweepError(f"maps=family:{family} needs map_size >= {MIN_SIZE[family]}, got {size}")
    if n_maps < 1:
        raise SweepError(f"n_maps must be >= 1, got {n_maps}")
    return MapSource("family", tuple(str(first_seed + i) for i in range(n_maps)), size=size, family=family)


def map_source(maps: str, n_maps: int, first_seed: int, size: int = 222, pool: int | None = None
               ) -> MapSource:
    """The maps a command line names: ``random``, ``office``, ``family:<name>`` (generated, ``n_maps`` from
    seed ``first_seed``, ``size`` cells a side where the generator takes one) or a folder of map files
    (``[<format>:]<folder>``, `folder_maps`; ``pool``: a DungeonMaps folder's pixels per cell side)."""
    if pool is not None and (maps in ("random", "office") or maps.startswith("family:")):
        raise SweepError(f"map_pool={pool} is for DungeonMaps images (maps=dungeon:<folder>), not "
                         f"generated maps (maps={maps})")
    if maps == "random":
        return random_maps(n_maps, first_seed, size)
    if maps == "office":
        return office_maps(n_maps, first_seed)
    if maps.startswith("family:"):
        return family_maps(maps.partition(":")[2], n_maps, first_seed, size)
    return folder_maps(maps, pool=pool)


def folder_maps(folder: str | os.PathLike, map_format: str | None = None, pool: int | None = None
                ) -> MapSource:
    """Every map file of a folder (a ROS yaml, not the image it names), read with `load_map`'s ``format``.

    ``map_format`` None: ``auto`` (by extension: images, ROS yaml, HouseExpo json), or the format a
    ``<format>:`` prefix of ``folder`` names, so that the command line can say it: ``maps=dungeon:<folder>``
    lists the folder's images and reads them as DungeonMaps (``maps=houseexpo:<folder>``: its json files).
    ``pool``: DungeonMaps image pixels per cell side (None: `tbde.world.map_sets.load_dungeon`'s 2).
    """
    if map_format is None:
        prefix, sep, rest = str(folder).partition(":")
        named = sep and prefix in MAP_FORMATS and not pathlib.Path(folder).is_dir()
        map_format, folder = (prefix, rest) if named else ("auto", folder)
    if map_format not in MAP_FORMATS:
        raise SweepError(f"map_format must be one of {list(MAP_FORMATS)}, got {map_format!r}")
    if pool is not None and map_format != "dungeon":
        raise SweepError(f"map_pool={pool} is for DungeonMaps images (maps=dungeon:<folder>), not "
                         f"{map_format} maps")
    path = pathlib.Path(folder)
    if not path.is_dir():
        raise SweepError(f"maps folder {path} does not exist")
    suffixes = format_suffixes(map_format)
    names = sorted(p.name for p in path.iterdir() if p.suffix.lower() in suffixes)
    # A ROS yaml names its image: list the yaml, not the image beside it.
    yaml_images = set()
    for name in names:
        if name.endswith((".yaml", ".yml")):
            try:
                import yaml

                yaml_images.add(pathlib.Path(str(yaml.safe_load((path / name).read_text())["image"])).name)
            except Exception:  # a malformed yaml is reported when it is loaded below
                pass
    names = [n for n in names if n not in yaml_images]
    if not names:
        what = "map images, ROS yaml or HouseExpo json" if map_format == "auto" else f"{map_format} map"
        raise SweepError(f"maps folder {path} has no {what} files ({', '.join(suffixes)})")
    source = MapSource("folder", tuple(names), folder=str(path), map_format=map_format, pool=pool)
    shapes = set()
    for name in names:
        try:
            shapes.add(source.load(name).shape)
        except MapError as err:
            raise SweepError(f"maps folder {path}: {err}") from err
    return source


@dataclass(frozen=True)
class Task:
    method: str
    team_size: int
    comm_range_m: float
    map_id: str
    run: int

    @property
    def key(self) -> tuple:
        return (self.method, self.team_size, _comm_str(self.comm_range_m), self.map_id, self.run)


def _comm_str(comm: float) -> str:
    return "inf" if math.isinf(comm) else f"{float(comm):g}"


def start_seed(map_index: int, run: int, team_size: int, base: int) -> int:
    """The world seed of one (map, run, team size): the same for every method and comm range."""
    return int(np.random.SeedSequence([base, map_index, run, team_size]).generate_state(1)[0])


@dataclass(frozen=True)
class Sweep:
    methods: tuple[str, ...]
    team_sizes: tuple[int, ...]
    comm_ranges_m: tuple[float, ...]
    maps: MapSource
    runs: int
    world: WorldConfig = field(default_factory=WorldConfig)
    method_params: dict = field(default_factory=dict)
    start_seed_base: int = 0

    def __post_init__(self):
        for name, values in (
            ("methods", self.methods),
            ("team_sizes", self.team_sizes),
            ("comm_ranges_m", self.comm_ranges_m),
            ("maps", self.maps.ids),
        ):
            if len(values) == 0:
                raise SweepError(f"{name} is empty: nothing to evaluate")
        if self.runs < 1:
            raise SweepError(f"runs must be >= 1, got {self.runs}")

    def tasks(self) -> list[Task]:
        return [
            Task(m, n, c, map_id, r)
            for n in self.team_sizes
            for c in self.comm_ranges_m
            for map_id in self.maps.ids
            for r in range(self.runs)
            for m in self.methods
        ]

    def identity(self) -> dict:
        """What must match for a results folder to be resumed."""
        world = {k: v for k, v in asdict(self.world).items() if k not in ("n_robots", "comm_range_m")}
        if world["start"] == "random":
            del world["start"]  # the default before it was a setting: earlier sweeps' folders still resume
        if world["completion_unknown_m2"] is None:  # likewise no unknown-area rule (ARiADNE's)
            del world["completion_unknown_m2"]
        if not world.get("robots_block"):  # likewise robots passing through each other (no waits then)
            world.pop("robots_block", None)
            world.pop("block_wait_ticks", None)
        maps = {"kind": self.maps.kind, "folder": self.maps.folder, "size": self.maps.size}
        if getattr(self.maps, "map_format", "auto") != "auto":
            maps["format"] = self.maps.map_format
        if getattr(self.maps, "pool", None) is not None:  # (absent: the default, as before it was a setting)
            maps["pool"] = self.maps.pool
        return {
            "maps": maps,
            "world": json.loads(json.dumps(world, default=str)),
            "start_seed_base": self.start_seed_base,
            "method_params": json.loads(json.dumps(self.method_params, default=str)),
        }

    def check(self) -> None:
        """Every failure we can foresee, before any episode runs."""
        from tbde.methods import make_method

        shapes = {self.maps.load(map_id).shape for map_id in self.maps.ids}
        for name in self.methods:
            method = make_method(name, **self.method_params.get(name, {}))  # unknown names raise here
            for n in self.team_sizes:  # e.g. a learned policy trained for one team size and map shape
                for shape in shapes:
                    try:
                        method.check_task(n, shape)
                    except ValueError as err:
                        raise SweepError(f"method {name!r}, team size {n}, maps {shape}: {err}") from err
        for n in self.team_sizes:
            try:
                WorldConfig.from_dict({**asdict(self.world), "n_robots": n})
            except ValueError as err:
                raise SweepError(f"team size {n}: {err}") from err
        for c in self.comm_ranges_m:
            try:
                WorldConfig.from_dict({**asdict(self.world), "comm_range_m": c})
            except ValueError as err:
                raise SweepError(f"comm range {c}: {err}") from err
        biggest = max(self.team_sizes)
        for map_id in self.maps.ids:
            try:
                ExplorationWorld(
                    self.maps.load(map_id),
                    WorldConfig.from_dict({**asdict(self.world), "n_robots": biggest}),
                    seed=0,
                )
            except (PlacementError, MapError) as err:
                raise SweepError(f"map {map_id} cannot hold a team of {biggest}: {err}") from err


def run_task(sweep: Sweep, task: Task) -> tuple[dict, list[dict]]:
    """One episode: its results row and its progress curve rows."""
    from tbde.methods import make_method

    grid = sweep.maps.load(task.map_id)
    map_index = sweep.maps.ids.index(task.map_id)
    seed = start_seed(map_index, task.run, task.team_size, sweep.start_seed_base)
    config = WorldConfig.from_dict(
        {**asdict(sweep.world), "n_robots": task.team_size, "comm_range_m": task.comm_range_m}
    )
    world = ExplorationWorld(grid, config, seed=seed)
    method = make_method(task.method, **sweep.method_params.get(task.method, {}))
    t0 = time.perf_counter()
    m = run_episode(world, method)
    wall = time.perf_counter() - t0
    row = {
        "method": task.method,
        "team_size": task.team_size,
        "comm_range_m": _comm_str(task.comm_range_m),
        "map_id": task.map_id,
        "run": task.run,
        "seed": seed,
        "time_s": round(m.time_s, 3),
        "distance_m": round(m.distance_m, 3),
        **world_anchor_metrics(world, m),
        "coverage": round(m.coverage, 6),
        "completed": int(m.completed),
        "exhausted": int(m.exhausted),
        "truncated": int(m.truncated),
        "decisions": m.decisions,
        "overlap": round(m.overlap, 5),
        "wall_s": round(wall, 4),
    }
    stride = max(1, round(CURVE_STEP_S / world.config.dt_s))  # the world's tick (dt_s=null: the map's)
    idx = np.arange(0, len(m.progress_t), stride)
    curve = [
        {
            "method": task.method,
            "team_size": task.team_size,
            "comm_range_m": row["comm_range_m"],
            "map_id": task.map_id,
            "run": task.run,
            "t_s": round(float(m.progress_t[i]), 3),
            "explored": round(float(m.progress_coverage[i]), 5),
        }
        for i in idx
    ]
    return row, curve


def _row_key(row: dict) -> tuple:
    return (row["method"], int(row["team_size"]), row["comm_range_m"], row["map_id"], int(row["run"]))


class EvalLedger(Ledger):
    """tbde-eval's folder: results.csv and curves.csv (a result implies its curve), sweep.json."""

    command = "tbde-eval"
    settings = "sweep.json"
    files = (("results.csv", RESULT_COLUMNS), ("curves.csv", CURVE_COLUMNS))

    def key(self, row: dict) -> tuple:
        return _row_key(row)

    def finished(self, rows: list[dict]) -> tuple[list[dict], list[dict]]:
        kept = _first_per_key(rows)
        return kept, kept

    def appended(self, result: tuple[dict, list[dict]]) -> list[tuple[str, list[dict]]]:
        row, curve = result
        return [("curves.csv", curve), ("results.csv", [row])]  # the curve first: a result implies its curve

    def postfix(self, result: tuple[dict, list[dict]]) -> dict:
        return {"method": result[0]["method"], "n": result[0]["team_size"]}


def run_sweep(sweep: Sweep, out: str | os.PathLike, workers: int = 1, progress: bool = True,
              launcher: str = "local", ray: RayConfig | None = None) -> list[dict]:
    """Run every task not yet in `out`/results.csv; returns all result rows (as text). One sweep at a time
    per folder (``out/.lock``). ``launcher``: ``"local"`` (``workers`` processes; 1: this one) or ``"ray"``
    (Ray tasks; ``ray``: the cluster's address or the local instance's CPUs)."""
    return run_resumable(EvalLedger(), sweep, out, run_task, workers, progress, launcher, ray)


def _first_per_key(rows: list[dict]) -> list[dict]:
    seen, kept = set(), []
    for r in rows:
        if _row_key(r) not in seen:
            seen.add(_row_key(r))
            kept.append(r)
    return kept
