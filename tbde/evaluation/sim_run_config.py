"""The schema of ``tbde-sim`` (``tbde/configs/sim.yaml``): methods, teams, maps and the physics settings."""

from __future__ import annotations

from dataclasses import dataclass, field

from tbde.config import RayConfig, need, seed_field
from tbde.evaluation.config import check_launcher, check_map_pool
from tbde.physics.sim_config import SimConfig


@dataclass
class SimRunConfig:
    """The Table 3 protocol in MuJoCo: every method on the same maps and starts, and in the grid world."""

    methods: list[str] = field(default_factory=lambda: ["nearest_frontier", "tbde_net", "next_best_view"])
    team_sizes: list[int] = field(default_factory=lambda: [2, 3, 4])
    # office (generated floor plans), random (the paper's generator), family:<name>, or a map folder
    maps: str = "office"
    n_maps: int = 10  # office / random maps (a folder: all of its maps)
    map_seed: int = 4_000_000  # first map seed, apart from training (0..999 999) and tbde-eval's maps
    map_pool: int | None = None  # maps=dungeon:<folder>: image pixels per cell side (null: 2; as tbde-eval's)
    runs: int = 1  # start draws per map
    start_seed: int = 0
    # None: nearest_frontier if among methods, else the first of methods
    baseline: str | None = None
    checkpoint: str | None = None  # tbde_net's checkpoint (None: the shipped one)
    workers: int = 2
    launcher: str = "local"  # local: workers= processes here; ray: Ray tasks (ray.address=, docs/cluster.md)
    ray: RayConfig = field(default_factory=RayConfig)
    out: str | None = None  # None: a new runs/<command>/<date>; an existing folder resumes its sweep
    progress: bool = True
    figure: bool = True  # fig10.png: the paths of video_method's episode on the first map, per team size
    video: str | None = "episode.gif"  # in out: one episode (.gif, or .mp4 with tbde[video]); None: none
    # None (derived from what the sweep runs): tbde_net if among methods, else the first method that is not
    # the baseline (the baseline if it is the only one)
    video_method: str | None = None
    # None: the middle of the sorted team_sizes (the upper middle of an even count): 3 of [2, 3, 4], 2 of [2]
    video_team_size: int | None = None
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self):
        check_launcher(self.launcher, self.ray)
        seed_field("map_seed", self.map_seed)
        seed_field("start_seed", self.start_seed)
        need(
            isinstance(self.maps, str) and bool(self.maps),
            "maps",
            "office, random or a map folder",
            self.maps,
        )
        need(isinstance(self.n_maps, int) and self.n_maps >= 1, "n_maps", "an integer >= 1", self.n_maps)
        check_map_pool(self.map_pool)
        need(isinstance(self.runs, int) and self.runs >= 1, "runs", "an integer >= 1", self.runs)
        need(isinstance(self.workers, int) and self.workers >= 1, "workers", "an integer >= 1", self.workers)
        need(len(self.methods) > 0, "methods", "a non-empty list of method names", self.methods)
        # Defaults that name a method or a team are derived from the sweep, never a clash with the user's own
        # methods or team_sizes; a value the user gives must be among them.
        if self.baseline is None:
            self.baseline = "nearest_frontier" if "nearest_frontier" in self.methods else self.methods[0]
        if self.video_method is None:
            others = [m for m in self.methods if m != self.baseline]
            self.video_method = "tbde_net" if "tbde_net" in self.methods else (others or [self.baseline])[0]
        need(
            self.baseline in self.methods,
            "baseline",
            f"one of the methods {list(self.methods)}",
            self.baseline,
        )
        need(
            len(self.team_sizes) > 0 and all(isinstance(n, int) and 1 <= n <= 8 for n in self.team_sizes),
            "team_sizes",
            "a non-empty list of integers in 1..8",
            self.team_sizes,
        )
        need(
            self.video_method in self.methods,
            "video_method",
            f"one of the methods {list(self.methods)}",
            self.video_method,
        )
        if self.video_team_size is None:
            self.video_team_size = sorted(self.team_sizes)[len(self.team_sizes) // 2]
        need(
            self.video_team_size in self.team_sizes,
            "video_team_size",
            f"one of team_sizes {self.team_sizes}",
            self.video_team_size,
        )
