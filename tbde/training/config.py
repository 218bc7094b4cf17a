"""The schema of ``tbde-train`` (``tbde/configs/train.yaml``): the trainer's settings and the run's parts.

`TrainConfig` is the root: the world (``env``), the model, the algorithm and the trainer, each
its own dataclass, so Hydra refuses a wrong key or type naming the field, and every default
lives here or in the part's own schema. Ranges are checked in ``__post_init__``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

from tbde.config import ConfigError, RayConfig, need, one_of, seed_field
from tbde.methods.registry import CLASSICAL_METHODS
from tbde.networks.config import MODELS, ModelConfig, TBDENetConfig
from tbde.objectives.config import AlgoConfig, MADDPGConfig
from tbde.training.registry import objective_of
from tbde.world.config import WorldConfig
from tbde.world.map_families import FAMILIES, MIN_SIZE

LOGGER_BACKENDS = ("wandb", "csv")
WANDB_MODES = ("offline", "online", "disabled")


@dataclass
class WarmStartConfig:
    """Behaviour cloning by DAgger before the RL updates (``tbde.training.warm_start``); 0 episodes: off."""

    episodes: int = 0
    teacher: str = "coordinated_utility"  # a classical method (tbde.methods.CLASSICAL_METHODS)
    beta_episodes: int = 20  # the teacher drives with probability 1 - episode / beta_episodes
    updates_per_episode: int = 16
    batch_size: int = 64
    capacity: int = 20000  # decisions kept (reservoir sampling over all seen)
    team_sizes: list[int] = field(default_factory=list)  # drawn per episode (empty: env.n_robots)
    # > 0: the teacher looks ahead (tbde.training.rollout_teacher): its best `rollouts` targets per decision
    # are each run to the episode's end on the ground truth, and the fastest is the label (privileged)
    rollouts: int = 0
    # another target replaces the teacher's own choice only if its rollout ends this share sooner
    rollout_margin: float = 0.0

    def __post_init__(self):
        need(self.episodes >= 0, "trainer.warm_start.episodes", ">= 0 (0: off)", self.episodes)
        one_of("trainer.warm_start.teacher", self.teacher, sorted(CLASSICAL_METHODS))
        need(self.beta_episodes >= 1, "trainer.warm_start.beta_episodes", ">= 1", self.beta_episodes)
        need(self.updates_per_episode >= 0, "trainer.warm_start.updates_per_episode", ">= 0",
             self.updates_per_episode)
        need(self.batch_size >= 1, "trainer.warm_start.batch_size", ">= 1", self.batch_size)
        need(self.capacity >= self.batch_size, "trainer.warm_start.capacity", ">= its batch_size",
             self.capacity)
        need(all(1 <= n <= 8 for n in self.team_sizes), "trainer.warm_start.team_sizes", "sizes in 1..8",
             self.team_sizes)
        need(0 <= self.rollouts <= 32, "trainer.warm_start.rollouts", "in 0..32 (0: the teacher as it is)",
             self.rollouts)
        need(0.0 <= self.rollout_margin < 1.0, "trainer.warm_start.rollout_margin", "in [0, 1)",
             self.rollout_margin)


@dataclass
class TrainerConfig:
    """What the trainer does whatever the objective: the budget, the warm start, the critic's head start.
    How an objective uses the data (MADDPG's replay and updates per batch, PPO's epochs) is its own
    config's (``algo.*``)."""

    episodes: int = 20000  # the paper converges within 20,000 episodes (0: the warm start only)
    max_minutes: float | None = None  # wall-clock budget: stop (with a final checkpoint) when it is spent
    # critic-only updates first (a warm-started actor meets an untrained critic)
    actor_warmup_updates: int = 0
    warm_start: WarmStartConfig = field(default_factory=WarmStartConfig)
    # torch's intra-op threads in the learner process while it trains; 0: auto (`learner_threads`: one per
    # core this process may use, shared with the collector processes, one core left to the rest of the
    # machine: 1 on 2 cores). With a busy process on 2 cores, 2 threads made preset=smoke 55 % slower.
    torch_threads: int = 0

    def __post_init__(self):
        need(self.episodes >= 1 or self.warm_start.episodes >= 1, "trainer.episodes",
             ">= 1 (0 only with trainer.warm_start.episodes >= 1)", self.episodes)
        need(self.max_minutes is None or (self.max_minutes > 0 and math.isfinite(self.max_minutes)),
             "trainer.max_minutes", "> 0 or null", self.max_minutes)
        need(self.actor_warmup_updates >= 0, "trainer.actor_warmup_updates", ">= 0",
             self.actor_warmup_updates)
        need(isinstance(self.torch_threads, int) and 0 <= self.torch_threads <= 1024, "trainer.torch_threads",
             "an integer in 0..1024 (0: auto)", self.torch_threads)


COLLECTOR_BACKENDS = ("local", "ray")


@dataclass
class CollectorConfig:
    """TorchRL collectors, one env per worker. ``backend=local``: Collector (workers: 1) or
    MultiSyncCollector (workers > 1 processes); ``backend=ray`` (``collector=ray``): RayCollector,
    one remote collector per worker on the Ray cluster of ``ray.address``."""

    backend: str = "local"
    frames_per_batch: int = 64  # decision steps per batch (over all workers)
    workers: int = 1
    # ray: push the learner's weights to the remote collectors every this many update rounds
    # (1: after each, as the local workers; more: less traffic, staler remote policies)
    weight_sync_every: int = 1
    cpus_per_worker: float = 1.0  # ray: CPUs each remote collector reserves

    def __post_init__(self):
        one_of("collector.backend", self.backend, COLLECTOR_BACKENDS)
        need(self.frames_per_batch >= 1, "collector.frames_per_batch", ">= 1", self.frames_per_batch)
        need(self.workers >= 1, "collector.workers", ">= 1", self.workers)
        need(self.frames_per_batch % self.workers == 0, "collector.frames_per_batch",
             f"a multiple of collector.workers ({self.workers})", self.frames_per_batch)
        need(self.weight_sync_every >= 1, "collector.weight_sync_every", ">= 1", self.weight_sync_every)
        need(self.cpus_per_worker > 0, "collector.cpus_per_worker", "> 0", self.cpus_per_worker)


@dataclass
class LoggerConfig:
    """CSV always (train.csv, eval.csv); wandb beside it, offline by default (``wandb sync`` later)."""

    backend: str = "wandb"
    mode: str = "offline"
    project: str = "tbde"

    def __post_init__(self):
        one_of("logger.backend", self.backend, LOGGER_BACKENDS)
        one_of("logger.mode", self.mode, WANDB_MODES)


def check_families(field_name: str, families) -> None:
    """A non-empty list of distinct map families (`tbde.world.map_families.FAMILIES`)."""
    allowed = f"a non-empty list of distinct map families out of {sorted(FAMILIES)}"
    need(isinstance(families, (list, tuple)) and len(families) >= 1, field_name, allowed, families)
    for name in families:
        need(name in FAMILIES, field_name, allowed + f" ({name!r} is not one)", families)
    need(len(set(families)) == len(families), field_name, allowed + " (one appears twice)", families)


def check_family_sizes(field_name: str, families: list[str], map_size: int) -> None:
    small = [f"{f} needs >= {MIN_SIZE[f]}" for f in families if MIN_SIZE[f] > map_size]
    fit = sorted(f for f in FAMILIES if MIN_SIZE[f] <= map_size)
    need(not small, field_name, f"map families drawn on map_size={map_size} cells ({'; '.join(small)}; "
         f"allowed at this size: {fit})", families)


@dataclass
class TrainMapsConfig:
    """The fixed training maps: ``count`` maps of each family in ``families`` (`tbde.world.map_families`),
    family f's k-th map drawn from seed ``seed + k``; the default is the paper's 10 random maps."""

    count: int = 10  # the paper's 10 fixed training maps (section 5.1), random starts every episode
    seed: int = 0  # each family's maps from seeds seed .. seed + count - 1 (random: random_map(seed + k))
    # map families, count maps each (count x len(families) in all), each episode on one of them uniformly
    families: list[str] = field(default_factory=lambda: ["random"])

    def __post_init__(self):
        need(self.count >= 1, "train_maps.count", ">= 1", self.count)
        seed_field("train_maps.seed", self.seed)
        check_families("train_maps.families", self.families)


@dataclass
class PeriodicEvalConfig:
    """The greedy policy against nearest and random frontier on held-out maps, during training."""

    every_episodes: int = 200  # 0: never
    n_maps: int = 10  # of each family in ``families``
    map_seed: int = 1000000  # held-out maps: seeds apart from training and from tbde-eval's defaults
    start_seed: int = 0
    # map families of the held-out maps (n_maps each; eval.csv adds each family's time when several)
    families: list[str] = field(default_factory=lambda: ["random"])

    def __post_init__(self):
        need(self.every_episodes >= 0, "eval.every_episodes", ">= 0 (0: never)", self.every_episodes)
        need(self.n_maps >= 1, "eval.n_maps", ">= 1", self.n_maps)
        seed_field("eval.map_seed", self.map_seed)
        seed_field("eval.start_seed", self.start_seed)
        check_families("eval.families", self.families)


@dataclass
class CheckpointConfig:
    every_episodes: int = 1000  # 0: only at the end
    keep: int = 3  # periodic checkpoints kept (last.pt and best.pt are always kept)
    # also store MADDPG's replay buffer: an exact resume (~1.2 GB per checkpoint at the paper's size;
    # last.pt is a hard link to the newest, best.pt never holds it)
    replay_buffer: bool = True

    def __post_init__(self):
        need(self.every_episodes >= 0, "checkpoint.every_episodes", ">= 0 (0: only at the end)",
             self.every_episodes)
        need(self.keep >= 1, "checkpoint.keep", ">= 1", self.keep)


@dataclass
class TrainConfig:
    """Everything one ``tbde-train`` run reads."""

    seed: int = 0
    device: str = "auto"  # auto (cuda if available) | cpu | cuda | cuda:1
    map_size: int = 222
    resume: str | None = None  # a checkpoint, or a run folder (its checkpoints/last.pt), to continue
    init: str | None = None  # a checkpoint whose actor starts this new run (e.g. the shipped one)
    out: str | None = None  # None: a new run folder runs/train/<date> (a resumed run: its own folder)
    # settings resume= may change (keys or sections, e.g. [algo.lr_actor, env]); recorded in resumes.yaml
    allow_changes: list[str] = field(default_factory=list)
    progress: bool = True
    env: WorldConfig = field(default_factory=WorldConfig)
    model: ModelConfig = field(default_factory=TBDENetConfig)  # model=tbde | cnn | dme_drl | tbde_candidates
    algo: AlgoConfig = field(default_factory=MADDPGConfig)  # algo=maddpg | algo=ppo (training.registry)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    ray: RayConfig = field(default_factory=RayConfig)  # collector=ray's cluster
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    train_maps: TrainMapsConfig = field(default_factory=TrainMapsConfig)
    eval: PeriodicEvalConfig = field(default_factory=PeriodicEvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)

    def __post_init__(self):
        need(self.map_size >= 16, "map_size", ">= 16", self.map_size)
        seed_field("seed", self.seed)
        check_family_sizes("train_maps.families", self.train_maps.families, self.map_size)
        check_family_sizes("eval.families", self.eval.families, self.map_size)
        tm, ev = self.train_maps, self.eval
        shared = [f for f in ev.families if f in tm.families]
        apart = ev.map_seed >= tm.seed + tm.count or ev.map_seed + ev.n_maps <= tm.seed
        need(not shared or apart, "eval.map_seed", f"a first seed whose eval.n_maps={ev.n_maps} maps miss "
             f"the training maps' seeds {tm.seed}..{tm.seed + tm.count - 1} (families {shared} are in both)",
             ev.map_seed)
        need(not self.allow_changes or self.resume is not None, "allow_changes", "empty without resume=",
             self.allow_changes)
        need(self.device == "auto" or self.device == "cpu" or self.device.startswith("cuda"), "device",
             "auto, cpu, cuda or cuda:<index>", self.device)
        objective_of(self.algo)  # a registered objective, with its own config class
        need(self.model.HEAD is not None, "model", f"the config of one model ({sorted(MODELS)} heads)",
             type(self.model).__name__)
        # a teacher's goal is rarely its sector's nearest target: cloning would drop most labels
        need(self.trainer.warm_start.episodes == 0 or self.model.action_head != "directions",
             "trainer.warm_start.episodes", "0 for model.action_head=directions (DME-DRL trains by MADDPG)",
             self.trainer.warm_start.episodes)


#: settings that moved in issue 21 (MADDPG's replay and updates are its own config's): old key -> new key
MOVED_KEYS = {f"trainer.{k}": f"algo.{k}" for k in (
    "batch_size", "slice_len", "slice_sampling", "buffer_size", "warmup_transitions", "updates_per_batch")}


def check_moved_keys(overrides) -> None:
    """Refuse a command-line ``key=value`` whose key moved (`MOVED_KEYS`), naming the new key."""
    for item in overrides:
        key = item.partition("=")[0].lstrip("+~")
        if key in MOVED_KEYS:
            raise ConfigError(f"{key} is now {MOVED_KEYS[key]} (MADDPG's own setting, algo=maddpg; PPO has "
                              f"algo.epochs and algo.minibatch_size): pass {MOVED_KEYS[key]}= instead")


def upgrade_config(saved: dict) -> dict:
    """A run's config as a checkpoint saved it, in today's layout: MADDPG's replay settings move from
    ``trainer`` to ``algo`` (a run of another objective never read them: they go), the model keeps
    the fields of its own class (``ModelConfig.from_dict``), and the maps' families, from before there were
    any, are ``[random]``, and its robots, from before teammates could block, passed through each other
    (``env.robots_block`` false). A current config comes back unchanged."""
    run = copy.deepcopy(saved)
    trainer, algo = run.get("trainer") or {}, run.setdefault("algo", {})
    for old in MOVED_KEYS:
        key = old.split(".", 1)[1]
        if key in trainer:
            value = trainer.pop(key)
            if algo.get("name", "maddpg") == "maddpg":
                algo.setdefault(key, value)
    if isinstance(run.get("model"), dict):
        run["model"] = ModelConfig.from_dict(run["model"]).to_dict()
    for section in ("train_maps", "eval"):  # a run from before map families trained on random maps only,
        if isinstance(run.get(section), dict):  # so a resume asking for others is refused as a change
            run[section].setdefault("families", ["random"])
    if isinstance(run.get("env"), dict):  # so a resume asking for robots_block is refused as a change
        run["env"].setdefault("robots_block", False)
    return run
