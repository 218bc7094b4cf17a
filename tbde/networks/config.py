"""The models' schemas (the ``model=`` group in Hydra): one class per model, the shared fields in a base.

- `ModelConfig`: what every model has (its name and action head, decisions in turn, weight sharing,
  the width and depth of its map encoder and trunk); the type of ``TrainConfig.model``.
- `MapNetConfig`: the models that read the robot's map layers through an encoder (MFE Transformer or
  CNN) with an optional LSTM and TBDE-Net's centralised Q critic. `TBDENetConfig` (``model=tbde``, the
  paper's defaults, section 4.2 and Figures 3 and 4; ``model=cnn`` is it on the CNN encoder) adds the
  pixel head; `DMEDRLConfig` (``model=dme_drl``) the direction sectors.
- `CandidatesConfig` (``model=tbde_candidates``): the pointer head over frontier candidate tokens.

Each refuses a key it does not have (Hydra checks keys and types; ``from_dict`` for a plain mapping);
the ranges are checked when ``OmegaConf.to_object`` builds them (``__post_init__``). A checkpoint holds
its model as a plain dict of the one ``ModelConfig`` of before, with every model's keys:
``ModelConfig.from_dict`` picks the class by ``action_head`` and drops the keys that model never read.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar

from tbde.config import check_keys, need, one_of

ENCODERS = ("transformer", "cnn")
MEMORIES = ("lstm", "none")
POOLS = ("mean", "flatten")
ACTION_HEADS = ("map", "candidates", "directions")
HEAD_TYPES = ("pixel", "pointer")  # model=tbde's action heads (model.head_type)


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
    """What every model has: the base of the model classes (build one of those, not this)."""

    #: the action head the class stands for (None: the base)
    HEAD: ClassVar[str | None] = None
    #: its sub-configs, by field name
    NESTED: ClassVar[dict[str, type]] = {}

    name: str = "tbde"
    # map: the paper's pixel head over every cell | directions: DME-DRL's sectors | candidates: a pointer
    # head over the robot's frontier candidates as tokens; each class has its own (the checkpoint's key)
    action_head: str = "map"
    # decisions in turn (training and evaluation): each asking robot decides after the earlier ones
    # and sees the goals its teammates in contact just chose; false: all at once (the paper)
    turns: bool = True
    share_params: bool = False  # false: one policy and one critic per robot (MADDPG); true: one for the team
    d_model: int = 512
    n_layers: int = 4
    n_heads: int = 8
    grid: int = 3  # grid x grid patches (74 x 74 cells each at 222 x 222)
    mlp_hidden: list[int] = field(default_factory=lambda: [512, 512])

    def __post_init__(self):
        one_of("model.action_head", self.action_head, ACTION_HEADS if self.HEAD is None else (self.HEAD,))
        for key in ("d_model", "n_layers", "n_heads", "grid"):
            need(getattr(self, key) >= 1, f"model.{key}", ">= 1", getattr(self, key))
        need(all(int(h) >= 1 for h in self.mlp_hidden), "model.mlp_hidden", "sizes >= 1", self.mlp_hidden)

    def _attention_heads_divide(self) -> None:
        need(self.d_model % self.n_heads == 0, "model.d_model",
             f"divisible by model.n_heads ({self.n_heads})", self.d_model)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ModelConfig:
        """From a plain mapping (a checkpoint's ``model``): the class of its ``action_head`` (called on
        the base) or ``cls``. Keys of the one ModelConfig of before that this model never read are
        dropped (older checkpoints hold every model's); any other unknown key raises ConfigError."""
        values = dict(values)
        target = model_class(values.get("action_head", "map")) if cls.HEAD is None else cls
        own = {f.name for f in fields(target)}
        return _build(target, {k: v for k, v in values.items() if k in own or k not in LEGACY_KEYS}, "model")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MapNetConfig(ModelConfig):
    """A model over the robot's map layers: an encoder, an optional LSTM, TBDE-Net's centralised Q critic."""

    NESTED: ClassVar[dict[str, type]] = {"critic": CriticConfig, "cnn": CNNConfig}

    encoder: str = "transformer"  # transformer (TBDE-Net's MFE) | cnn (DME-DRL-style)
    memory: str = "lstm"  # lstm | none (feed-forward head)
    pool: str = "mean"  # mean: average the patch tokens | flatten: concatenate them (keeps where)
    distances: bool = False  # not in the paper: the planner's path lengths as an input layer
    lstm_hidden: int | None = 512  # None: the trunk's width
    critic: CriticConfig = field(default_factory=CriticConfig)
    cnn: CNNConfig = field(default_factory=CNNConfig)  # encoder=cnn

    def __post_init__(self):
        super().__post_init__()
        one_of("model.encoder", self.encoder, ENCODERS)
        one_of("model.memory", self.memory, MEMORIES)
        one_of("model.pool", self.pool, POOLS)
        if self.encoder == "transformer":
            self._attention_heads_divide()
        need(self.lstm_hidden is None or self.lstm_hidden >= 1, "model.lstm_hidden", ">= 1 or null",
             self.lstm_hidden)
        if self.critic.linear_travel:
            need(self.distances and self.critic.action_features, "model.critic.linear_travel",
                 "false unless model.distances and model.critic.action_features are true", True)


@dataclass
class TBDENetConfig(MapNetConfig):
    """TBDE-Net (``model=tbde``; ``model=cnn`` on the CNN encoder): the paper's pixel head over every cell."""

    HEAD: ClassVar[str] = "map"
    NESTED: ClassVar[dict[str, type]] = {**MapNetConfig.NESTED, "head": HeadConfig}

    head: HeadConfig = field(default_factory=HeadConfig)  # the pixel head's sizes
    # pixel: the paper's deconvolution to H x W logits masked to the frontier cells | pointer: each of the
    # robot's ``candidates`` nearest frontier targets scored from the MFE token at its cell, its candidate
    # features and the LSTM state (tbde.networks.pointer; with share_params, any map and team size)
    head_type: str = "pixel"
    candidates: int = 32  # head_type=pointer: the nearest frontier targets each robot scores

    def __post_init__(self):
        super().__post_init__()
        one_of("model.head_type", self.head_type, HEAD_TYPES)
        if self.head_type == "pointer":
            need(1 <= self.candidates <= 1024, "model.candidates", "in 1..1024", self.candidates)
            need(self.encoder == "transformer", "model.encoder",
                 "transformer for model.head_type=pointer (it reads the MFE's patch tokens)", self.encoder)
            need(not self.head.skip, "model.head.skip", "false for model.head_type=pointer (a pixel-head "
                 "option)", self.head.skip)


@dataclass
class DMEDRLConfig(MapNetConfig):
    """DME-DRL (He et al., ICPADS 2020; ``model=dme_drl``), the paper's learned baseline: a CNN over the
    robot's map layers with an LSTM, and a direction head: one logit per sector (8, as its code), each
    standing for the sector's nearest frontier target (`tbde.world.sectors`); a masked categorical over
    the sectors that hold one. The centralised critic is TBDE-Net's on the CNN encoder. Shared weights:
    the CNN pools adaptively, so one actor runs any map size and team size."""

    HEAD: ClassVar[str] = "directions"

    name: str = "dme_drl"
    action_head: str = "directions"
    sectors: int = 8
    encoder: str = "cnn"
    share_params: bool = True
    d_model: int = 128
    mlp_hidden: list[int] = field(default_factory=lambda: [128])
    lstm_hidden: int | None = 64
    # downsample 3: 222 x 222 -> 74 x 74 before the convs, ~9x cheaper updates on a CPU
    cnn: CNNConfig = field(default_factory=lambda: CNNConfig(channels=[16, 32, 32], pooled=4, downsample=3))
    critic: CriticConfig = field(default_factory=lambda: CriticConfig(mlp_hidden=[128], head_hidden=[64]))

    def __post_init__(self):
        super().__post_init__()
        need(2 <= self.sectors <= 64, "model.sectors", "in 2..64", self.sectors)


@dataclass
class CandidatesConfig(ModelConfig):
    """The frontier-candidate policy (``model=tbde_candidates``, `tbde.networks.candidate_ranker`): each
    robot's ``candidates`` nearest frontier targets as tokens attend to its pooled map (grid x grid patches)
    and to each other; a pointer head scores them. One copy of the weights for every robot (no layer is
    sized by the map or the team) and no recurrent state; its critics (MADDPG's Q, PPO's V)
    are sized like it."""

    HEAD: ClassVar[str] = "candidates"

    name: str = "tbde_candidates"
    action_head: str = "candidates"
    candidates: int = 32  # the nearest targets each robot scores
    share_params: bool = True
    d_model: int = 64
    n_layers: int = 2
    n_heads: int = 4
    grid: int = 8
    mlp_hidden: list[int] = field(default_factory=lambda: [128])

    def __post_init__(self):
        super().__post_init__()
        need(1 <= self.candidates <= 1024, "model.candidates", "in 1..1024", self.candidates)
        need(self.share_params, "model.share_params", "true for model=tbde_candidates (one copy of the "
             "weights runs any team size)", self.share_params)
        self._attention_heads_divide()


#: the model class of each action head
MODELS: dict[str, type[ModelConfig]] = {c.HEAD: c for c in (TBDENetConfig, DMEDRLConfig, CandidatesConfig)}
#: the fields of the one ModelConfig before each model had its own class (what older checkpoints hold)
LEGACY_KEYS = frozenset({
    "name", "action_head", "candidates", "sectors", "turns", "encoder", "memory", "share_params", "d_model",
    "n_layers", "n_heads", "grid", "pool", "distances", "mlp_hidden", "lstm_hidden", "head", "critic", "cnn",
})


def model_class(action_head: str) -> type[ModelConfig]:
    """The model class of an action head (a checkpoint's ``model.action_head``)."""
    one_of("model.action_head", action_head, sorted(MODELS))
    return MODELS[action_head]


def _build(cls, values: dict, where: str):
    check_keys(where, cls, values)
    for key, sub in cls.NESTED.items():
        if key in values and isinstance(values[key], dict):
            check_keys(f"{where}.{key}", sub, values[key])
            values[key] = sub(**values[key])
    return cls(**values)
