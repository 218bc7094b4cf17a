"""The model's schema (``model=`` in Hydra): TBDE-Net's sizes and the switches beyond the paper.

The defaults are the paper's (section 4.2, Figures 3 and 4); ``tbde/configs/model/cnn.yaml`` and the
presets override them. Hydra checks every key and type against these dataclasses; the ranges are
checked when ``OmegaConf.to_object`` builds them (``__post_init__``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from tbde.config import check_keys, need, one_of

ENCODERS = ("transformer", "cnn")
MEMORIES = ("lstm", "none")
POOLS = ("mean", "flatten")
ACTION_HEADS = ("map", "candidates", "directions")


@dataclass
class HeadConfig:
    """The map action head: Linear -> seed_shape -> ConvTranspose2d layers -> 1-channel logits."""

    seed_shape: list[int] = field(default_factory=lambda: [5, 64, 64])
    deconv_channels: list[int] = field(default_factory=lambda: [32, 16])
    skip: bool = False  # not in the paper: the last conv also sees the input layers at each cell
    skip_distance_scale: float = 1.0  # the path-length layer reaches the skip as this x cells

    def __post_init__(self):
        need(len(self.seed_shape) == 3 and all(int(v) >= 1 for v in self.seed_shape),
             "model.head.seed_shape", "3 sizes >= 1 (channels, rows, cols)", self.seed_shape)
        need(all(int(c) >= 1 for c in self.deconv_channels), "model.head.deconv_channels", "sizes >= 1",
             self.deconv_channels)
        need(self.skip_distance_scale > 0, "model.head.skip_distance_scale", "> 0", self.skip_distance_scale)


@dataclass
class CriticConfig:
    mlp_hidden: list[int] = field(default_factory=lambda: [512, 512])
    head_hidden: list[int] = field(default_factory=lambda: [256])
    action_features: bool = True  # each robot's chosen cell and its offset, next to the map features
    linear_travel: bool = False  # not in the paper (needs distances): Q + a linear term in each travel

    def __post_init__(self):
        need(all(int(h) >= 1 for h in self.mlp_hidden), "model.critic.mlp_hidden", "sizes >= 1",
             self.mlp_hidden)
        need(all(int(h) >= 1 for h in self.head_hidden), "model.critic.head_hidden", "sizes >= 1",
             self.head_hidden)


@dataclass
class CNNConfig:
    channels: list[int] = field(default_factory=lambda: [32, 64, 64, 64])
    pooled: int = 4
    downsample: int = 1  # average k x k blocks of the input first (k^2 cheaper convs)

    def __post_init__(self):
        need(len(self.channels) >= 1 and all(int(c) >= 1 for c in self.channels), "model.cnn.channels",
             "one or more sizes >= 1", self.channels)
        need(self.pooled >= 1, "model.cnn.pooled", ">= 1", self.pooled)
        need(self.downsample >= 1, "model.cnn.downsample", ">= 1", self.downsample)


@dataclass
class ModelConfig:
    """TBDE-Net's actor and critic (``tbde.modules.factory.build_actor_critic``)."""

    name: str = "tbde"
    # map: the paper's pixel head over every cell | candidates: a pointer head over the robot's
    # frontier candidates as tokens (tbde.modules.candidates; any map size and team size)
    action_head: str = "map"
    candidates: int = 32  # action_head=candidates: the nearest targets each robot scores
    # action_head=directions (DME-DRL, model=dme_drl): direction sectors, each standing for its
    # nearest frontier target (tbde.world.sectors)
    sectors: int = 8
    # decisions in turn (training and evaluation): each asking robot decides after the earlier ones
    # and sees the goals its teammates in contact just chose; false: all at once (the paper)
    turns: bool = True
    encoder: str = "transformer"  # transformer (TBDE-Net's MFE) | cnn (DME-DRL-style)
    memory: str = "lstm"  # lstm | none (feed-forward head)
    share_params: bool = False  # false: one policy and one critic per robot (MADDPG); true: one for the team
    d_model: int = 512
    n_layers: int = 4
    n_heads: int = 8
    grid: int = 3  # grid x grid patches (74 x 74 cells each at 222 x 222)
    pool: str = "mean"  # mean: average the patch tokens | flatten: concatenate them (keeps where)
    distances: bool = False  # not in the paper: the planner's path lengths as an input layer
    mlp_hidden: list[int] = field(default_factory=lambda: [512, 512])
    lstm_hidden: int | None = 512  # None: the trunk's width
    head: HeadConfig = field(default_factory=HeadConfig)
    critic: CriticConfig = field(default_factory=CriticConfig)
    cnn: CNNConfig = field(default_factory=CNNConfig)

    def __post_init__(self):
        one_of("model.action_head", self.action_head, ACTION_HEADS)
        need(1 <= self.candidates <= 1024, "model.candidates", "in 1..1024", self.candidates)
        need(2 <= self.sectors <= 64, "model.sectors", "in 2..64", self.sectors)
        if self.action_head == "candidates":
            need(self.share_params, "model.share_params", "true for action_head=candidates (one copy "
                 "of the weights runs any team size)", self.share_params)
            need(self.memory == "none", "model.memory", "none for action_head=candidates", self.memory)
        one_of("model.encoder", self.encoder, ENCODERS)
        one_of("model.memory", self.memory, MEMORIES)
        one_of("model.pool", self.pool, POOLS)
        for key in ("d_model", "n_layers", "n_heads", "grid"):
            need(getattr(self, key) >= 1, f"model.{key}", ">= 1", getattr(self, key))
        if self.encoder == "transformer":
            need(self.d_model % self.n_heads == 0, "model.d_model",
                 f"divisible by model.n_heads ({self.n_heads})", self.d_model)
        need(all(int(h) >= 1 for h in self.mlp_hidden), "model.mlp_hidden", "sizes >= 1", self.mlp_hidden)
        need(self.lstm_hidden is None or self.lstm_hidden >= 1, "model.lstm_hidden", ">= 1 or null",
             self.lstm_hidden)
        if self.critic.linear_travel:
            need(self.distances and self.critic.action_features, "model.critic.linear_travel",
                 "false unless model.distances and model.critic.action_features are true", True)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ModelConfig:
        """From a plain mapping (a checkpoint's ``model``); unknown keys raise ConfigError naming them."""
        return _build(cls, dict(values), "model")

    def to_dict(self) -> dict:
        return asdict(self)


def _build(cls, values: dict, where: str):
    check_keys(where, cls, values)
    nested = {"head": HeadConfig, "critic": CriticConfig, "cnn": CNNConfig}
    for key, sub in nested.items():
        if key in values and isinstance(values[key], dict) and cls is ModelConfig:
            values[key] = _build(sub, dict(values[key]), f"{where}.{key}")
    return cls(**values)
