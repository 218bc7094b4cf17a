"""The schema of ``tbde-eval`` (``tbde/configs/eval.yaml``): what to sweep, on which maps, against what."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from typing import Any

from tbde.config import ConfigError, RayConfig, need, one_of, seed_field
from tbde.evaluation.video import check_video_path
from tbde.world.config import WorldConfig
from tbde.world.map_files import MAP_FORMATS

#: where the episodes of tbde-eval and tbde-sim run: this machine (``workers=`` processes) or Ray tasks
LAUNCHERS = ("local", "ray")


def check_launcher(launcher: str, ray: RayConfig) -> None:
    """Fail early on a launcher that cannot run: an unknown name, clashing Ray settings, Ray not installed."""
    one_of("launcher", launcher, LAUNCHERS)
    ray.check()
    if launcher == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError('launcher=ray needs Ray, which is not installed: pip install "tbde[ray]"')


def check_map_pool(pool) -> None:
    """``map_pool`` (tbde-eval, tbde-sim): null or DungeonMaps image pixels per cell side."""
    ok = pool is None or (isinstance(pool, int) and not isinstance(pool, bool) and 1 <= pool <= 64)
    need(ok, "map_pool", "null or an integer in 1..64 (DungeonMaps image pixels per cell side, for "
         "maps=dungeon:<folder>)", pool)


@dataclass
class ProtocolConfig:
    """A named sweep (``protocol=quick`` / ``protocol=paper``; ``protocol=ariadne`` / ``marvel`` also set
    ``env``: docs/commands.md, "Anchor protocols"); the top-level keys override it."""

    methods: list[str] = field(default_factory=lambda: ["nearest_frontier", "random_frontier"])
    team_sizes: list[int] = field(default_factory=lambda: [2, 3])
    comm_ranges_m: list[float] = field(default_factory=lambda: [5.0])
    n_maps: int = 5
    runs: int = 2
    # the map convention the protocol is defined on (`load_map`'s format); when set, maps= is <format>:<dir>
    map_format: str | None = None

    def __post_init__(self):
        one_of("protocol.map_format", self.map_format, [f for f in MAP_FORMATS if f != "auto"] + [None])


@dataclass
class EvalConfig:
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    methods: list[str] = field(default_factory=list)
    team_sizes: list[int] = field(default_factory=list)
    comm_ranges_m: list[float] = field(default_factory=list)
    maps: str = "random"  # random, office, family:<name> (tbde.world.map_families), or [<format>:]<folder>
    n_maps: int = 5
    runs: int = 2
    map_seed: int = 1000000  # evaluation maps: seeds kept apart from training (0..999999)
    map_size: int = 222
    # maps=dungeon:<folder>: image pixels per cell side (null: 2, the 0.4 m cells of MARVEL's and DARE's test
    # sets; 1: ARiADNE's and IR2's pixels, 0.2 m)
    map_pool: int | None = None
    start_seed: int = 0  # base of the paired start seeds
    # The method under study (``method=<name> method.<param>=...``): added to the sweep with these settings.
    method: Any = None
    # the ratios' references; None (derived from the sweep): nearest_frontier if swept, else the first swept
    # method (of methods, then the method under study, then checkpoints)
    baselines: list[str] | None = None
    checkpoint: str | None = None  # shortcut for method tbde_net's checkpoint
    # several learned policies side by side: each "<label>:<checkpoint>" adds method tbde_net:<label>
    # (dme_drl:<label> for a DME-DRL checkpoint)
    checkpoints: list[str] = field(default_factory=list)
    workers: int = 2  # processes of launcher=local (1: episodes in this process)
    launcher: str = "local"  # local: this machine; ray: Ray tasks, one CPU each (docs/cluster.md)
    ray: RayConfig = field(default_factory=RayConfig)
    out: str | None = None  # None: a new runs/<command>/<date>; an existing folder resumes its sweep
    progress: bool = True
    env: WorldConfig = field(default_factory=WorldConfig)

    def __post_init__(self):
        check_launcher(self.launcher, self.ray)
        seed_field("map_seed", self.map_seed)
        seed_field("start_seed", self.start_seed)
        need(self.n_maps >= 1, "n_maps", ">= 1", self.n_maps)
        need(self.runs >= 1, "runs", ">= 1", self.runs)
        need(self.map_size >= 16, "map_size", ">= 16", self.map_size)
        check_map_pool(self.map_pool)
        need(self.workers >= 1, "workers", ">= 1", self.workers)
        labels = []
        for item in self.checkpoints:
            label, _, path = str(item).partition(":")
            need(bool(label) and label.replace("_", "").isalnum() and bool(path), "checkpoints",
                 "items <label>:<checkpoint path>, labels of letters, digits and _", item)
            need(label not in labels, "checkpoints", "items with distinct labels", item)
            labels.append(label)
        fmt = self.protocol.map_format
        need(fmt is None or self.maps.startswith(f"{fmt}:"), "maps",
             f"a folder of {fmt} maps, maps={fmt}:<folder>, under this protocol (it is defined on them; "
             "docs/commands.md, \"Anchor protocols\")", self.maps)
        if self.baselines is None:
            self.baselines = self._default_baselines()

    def _default_baselines(self) -> list[str]:
        swept = list(self.methods)
        if self.method is not None:
            from tbde.methods.config import method_params

            swept.append(method_params(self.method)[0])
        if not swept and self.checkpoints:  # only checkpoints: the first one's method, as tbde-eval names it
            from tbde.methods.registry import learned_method

            label, path = next(iter(self.labelled_checkpoints().items()))
            try:
                swept.append(f"{learned_method(path)}:{label}")
            except Exception:  # an unreadable checkpoint is reported when the sweep is built
                return []
        if "nearest_frontier" in swept:
            return ["nearest_frontier"]
        return swept[:1]

    def labelled_checkpoints(self) -> dict[str, str]:
        """{label: path} of ``checkpoints``."""
        return dict(str(item).split(":", 1) for item in self.checkpoints)


@dataclass
class ExploreConfig:
    """The schema of ``tbde-explore`` (``tbde/configs/explore.yaml``): one episode, its picture, metrics."""

    method: Any = None  # the method group (default nearest_frontier): ``method=<name> method.<param>=...``
    map: str | None = None  # a map file (PNG/PGM image or ROS map_server YAML); None: a random map
    map_seed: int = 0  # seed of the random map
    map_size: int = 222  # side of the random map in cells
    resolution: float | None = None  # m per cell for image maps (None: 0.1)
    seed: int = 0  # seed of the start positions
    checkpoint: str | None = None  # shortcut for method tbde_net's checkpoint
    out: str = "runs/explore"
    video: str | None = None  # an animation of the episode: a .gif, or a .mp4 (pip install "tbde[video]")
    video_fps: int = 10  # frames per second of the video (200 frames at most: sped up if needed)
    env: WorldConfig = field(default_factory=WorldConfig)

    def __post_init__(self):
        seed_field("map_seed", self.map_seed)
        seed_field("seed", self.seed)
        need(self.map_size >= 16, "map_size", ">= 16", self.map_size)
        need(self.resolution is None or self.resolution > 0, "resolution", "> 0 or null", self.resolution)
        if self.video is not None:
            check_video_path(self.video, "video")
        need(not isinstance(self.video_fps, bool) and isinstance(self.video_fps, int)
             and 1 <= self.video_fps <= 50, "video_fps", "an int in [1, 50]", self.video_fps)
