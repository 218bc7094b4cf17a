"""TBDE-Net's policy net (paper 4.2, Figure 3) as a TorchRL actor.

Pipeline (``make_policy``), all keys under the "agents" group (agents are a batch dim):

1. ``TensorDictModule(PolicyTrunk)``: observation -> ``PolicyChannels`` (7 layers) -> encoder
   (``TransformerMFE`` or ``CNNEncoder``) -> MLP -> ("agents", "embedding").
2. memory="lstm": ``AgentLSTM`` (torchrl ``LSTMModule``; per-agent recurrent state in
   ("agents", "recurrent_state_h" / "recurrent_state_c"), written to ("next", "agents", ...),
   zeroed where the root "is_init" is True) -> ("agents", "memory"). memory="none": skipped.
3. ``TensorDictModule(MapHead)``: Linear -> unflatten (5, 64, 64) -> ConvTranspose2d layers ->
   Conv2d to 1 channel -> bilinear resize to (H, W) -> ("agents", "logits") over H*W cells.
4. ``ProbabilisticActor`` with ``MaskedCategorical(logits, mask=("agents", "action_mask"))`` ->
   ("agents", "action"), a flat cell index. Default interaction RANDOM (training: sample);
   under ``set_interaction_type(InteractionType.DETERMINISTIC)`` (or MODE) it takes the masked
   argmax (testing).

Recurrence: step by step (collector; default) or over whole sequences under
``torchrl.modules.set_recurrent_mode(True)``, with time the last batch dim of the root
tensordict (e.g. (B, T) root, (B, T, n) agents). The env needs ``InitTracker()`` and
``primer(policy, n_agents)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import InteractionType, TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import LSTMModule, MaskedCategorical, ProbabilisticActor

from tbde.modules.agents import AgentStack
from tbde.modules.channels import PolicyChannels
from tbde.modules.mfe import make_encoder

AGENTS = "agents"
OBS_KEYS = [
    (AGENTS, "observation", "local_map"),
    (AGENTS, "observation", "cell"),
    (AGENTS, "observation", "teammate_cell"),
    (AGENTS, "observation", "teammate_goal"),
    (AGENTS, "action_mask"),
]
#: The planner's path lengths, for models built with ``distances=True`` (ExplorationEnv(distances=True)).
DISTANCE_KEY = (AGENTS, "observation", "target_distance")
EMBED_KEY = (AGENTS, "embedding")
MEMORY_KEY = (AGENTS, "memory")
LOGITS_KEY = (AGENTS, "logits")
ACTION_KEY = (AGENTS, "action")
MASK_KEY = (AGENTS, "action_mask")
H_KEY, C_KEY = (AGENTS, "recurrent_state_h"), (AGENTS, "recurrent_state_c")


def make_mlp(in_dim: int, hidden: tuple[int, ...], activate_last: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, h in enumerate(hidden):
        layers.append(nn.Linear(in_dim, h))
        if activate_last or i < len(hidden) - 1:
            layers.append(nn.ReLU())
        in_dim = h
    return nn.Sequential(*layers)


def obs_keys(distances: bool = False) -> list:
    """The actor's observation keys, in ``PolicyChannels.forward``'s order."""
    return OBS_KEYS + [DISTANCE_KEY] if distances else list(OBS_KEYS)


class PolicyTrunk(nn.Module):
    """Observation -> 7 channels (8 with ``distances``) -> encoder -> MLP: (..., n, mlp_hidden[-1]).

    The channels have no parameters; encoder + MLP are one copy per agent (``AgentStack``), or
    one shared copy when ``shared``.
    """

    def __init__(self, map_size=(222, 222), encoder="transformer", mlp_hidden=(512, 512),
                 n_agents: int | None = None, shared: bool = False, distances: bool = False,
                 **encoder_kwargs):
        super().__init__()
        self.channels = PolicyChannels(distances)

        def tower():
            enc = make_encoder(encoder, self.channels.n_layers, map_size, **encoder_kwargs)
            return nn.Sequential(enc, make_mlp(enc.out_dim, tuple(mlp_hidden)))

        self.towers = AgentStack(tower, n_agents, shared, feature_dims=3)
        enc_dim = self.towers[0][0].out_dim
        self.out_dim = mlp_hidden[-1] if mlp_hidden else enc_dim

    def forward(self, *obs):
        return self.towers(self.channels(*obs))


class MapHead(nn.Module):
    """(..., in_dim) -> logits (..., H*W): Linear to 5x64x64, deconvs, 1-channel conv, bilinear.

    Default: ConvTranspose2d(5, 32, 4, 2) -> 130^2, ConvTranspose2d(32, 16, 4, 2) -> 262^2,
    Conv2d(16, 1, 3, 1) -> 260^2, bilinear -> (H, W); ReLU between layers, none on the logits.

    ``skip_channels > 0`` (not in the paper; a U-Net-style skip): the deconvolved features are
    resized to (H, W) first and the last convolution (same padding) sees them next to the policy's
    input layers ``forward(x, layers)`` (..., skip_channels, H, W), so a cell's logit can depend
    on what lies at that cell (e.g. its path length) without a map-sized linear decoder. The
    weights on the input layers start at zero (the untrained head is the deconvolution's alone).
    """

    def __init__(
        self,
        in_dim: int,
        map_size=(222, 222),
        seed_shape=(5, 64, 64),
        deconv_channels=(32, 16),
        deconv_kernel: int = 4,
        deconv_stride: int = 2,
        conv_kernel: int = 3,
        skip_channels: int = 0,
    ):
        super().__init__()
        self.map_size = tuple(map_size)
        self.seed_shape = tuple(seed_shape)
        self.skip_channels = int(skip_channels)
        c = seed_shape[0]
        self.linear = nn.Linear(in_dim, c * seed_shape[1] * seed_shape[2])
        layers: list[nn.Module] = [nn.ReLU()]
        for co in deconv_channels:
            layers += [nn.ConvTranspose2d(c, co, deconv_kernel, deconv_stride), nn.ReLU()]
            c = co
        if self.skip_channels:
            self.net = nn.Sequential(*layers)
            self.out = nn.Conv2d(c + self.skip_channels, 1, conv_kernel, 1, padding=conv_kernel // 2)
            with torch.no_grad():
                self.out.weight[:, c:] = 0.0
        else:
            layers.append(nn.Conv2d(c, 1, conv_kernel, 1))
            self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor, layers: torch.Tensor | None = None) -> torch.Tensor:
        lead = x.shape[:-1]
        y = self.linear(x.reshape(-1, x.shape[-1])).reshape(-1, *self.seed_shape)
        y = self.net(y)
        y = F.interpolate(y, size=self.map_size, mode="bilinear", align_corners=False)
        if self.skip_channels:
            if layers is None:
                raise ValueError("this MapHead has a skip connection: pass the input layers")
            y = self.out(torch.cat([y, layers.reshape(-1, *layers.shape[-3:])], dim=-3))
        return y.reshape(*lead, self.map_size[0] * self.map_size[1])


class SkipHead(nn.Module):
    """``AgentStack`` of skip ``MapHead``s fed with the policy's input layers, rebuilt from the
    observation (the channels have no parameters; storing them would cost 8 x H x W floats).

    Its ``PolicyChannels`` give the path-length layer as ``distance_scale`` x the length in cells,
    not scaled by the map side as for the encoder: Adam moves a weight by about the learning rate
    per update, so after a few hundred updates (|w| ~ 0.05) targets 10 cells apart must already
    differ by a unit of logit or more.
    """

    def __init__(self, channels: PolicyChannels, heads: AgentStack):
        super().__init__()
        self.channels, self.heads = channels, heads

    def forward(self, x, *obs):
        return self.heads(x, self.channels(*obs))


def _select(td: TensorDictBase, dim: int, i: int) -> TensorDictBase:
    return td[(slice(None),) * dim + (i,)]


class AgentLSTM(TensorDictModuleBase):
    """torchrl ``LSTMModule`` over the agent group, one recurrent state per agent.

    Reads ("agents", in_key), ("agents", "recurrent_state_h"/"_c") (n, 1, hidden) per step and
    the root "is_init" (expanded to the agents); writes ("agents", out_key) and
    ("next", "agents", "recurrent_state_h"/"_c"). In recurrent mode the agents' time dim (the
    root's last batch dim) is moved last for the ``LSTMModule`` and back afterwards.
    """

    _owns_tensordict_primers = True  # get_primers_from_module: use ours, not the inner module's

    def __init__(self, input_size: int, hidden_size: int, in_key=EMBED_KEY, out_key=MEMORY_KEY,
                 n_agents: int | None = None, shared: bool = False):
        super().__init__()
        if not shared and (n_agents is None or n_agents < 1):
            raise ValueError(f"n_agents must be >= 1 for per-agent LSTMs, got {n_agents!r}")

        def make():
            return LSTMModule(
                input_size=input_size,
                hidden_size=hidden_size,
                in_keys=["x", "recurrent_state_h", "recurrent_state_c"],
                out_keys=["y", ("next", "recurrent_state_h"), ("next", "recurrent_state_c")],
            )

        self.lstms = nn.ModuleList([make() for _ in range(1 if shared else n_agents)])
        self.n_agents = n_agents
        self.in_key, self.out_key = in_key, out_key
        self.in_keys = [in_key, H_KEY, C_KEY, "is_init"]
        self.out_keys = [out_key, ("next", *H_KEY), ("next", *C_KEY)]

    @property
    def lstm(self) -> LSTMModule:
        """The first (or shared) LSTMModule: its recurrent mode and primer specs stand for all."""
        return self.lstms[0]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agents = tensordict.get(AGENTS)
        x = agents.get(self.in_key[-1])
        bs = agents.batch_size
        is_init = tensordict.get("is_init", None)
        if is_init is None:
            is_init = torch.zeros(*tensordict.batch_size, 1, dtype=torch.bool, device=x.device)
        is_init = is_init.unsqueeze(-2).expand(*bs, 1)
        sub = {"x": x, "is_init": is_init}
        h, c = agents.get(H_KEY[-1], None), agents.get(C_KEY[-1], None)
        if h is not None:
            sub["recurrent_state_h"], sub["recurrent_state_c"] = h, c
        recurrent = self.lstm.recurrent_mode
        if recurrent:
            if len(bs) < 2:
                raise ValueError("recurrent mode needs a time dim before the agent dim")
            sub = {k: v.transpose(len(bs) - 1, len(bs) - 2) for k, v in sub.items()}
            sbs = (*bs[:-2], bs[-1], bs[-2])
        else:
            sbs = bs
        sub = TensorDict(sub, batch_size=sbs, device=None)
        if len(self.lstms) == 1:
            out = self.lstm(sub)
        else:  # agent i's LSTM on agent i's slice; the agent dim is sbs[-2] in recurrent mode
            d = len(sbs) - (2 if recurrent else 1)
            out = torch.stack([m(_select(sub, d, i))
                               for i, m in enumerate(self.lstms)], dim=d)
        y = out.get("y")
        h1, c1 = out.get(("next", "recurrent_state_h")), out.get(("next", "recurrent_state_c"))
        if recurrent:
            y, h1, c1 = (v.transpose(len(bs) - 1, len(bs) - 2) for v in (y, h1, c1))
        agents.set(self.out_key[-1], y)
        if "next" not in tensordict.keys():
            tensordict.set("next", TensorDict({}, batch_size=tensordict.batch_size))
        nxt = tensordict.get("next")
        if AGENTS not in nxt.keys():
            nxt.set(AGENTS, TensorDict({}, batch_size=bs))
        nxt.get(AGENTS).update({H_KEY[-1]: h1, C_KEY[-1]: c1})
        return tensordict

    def make_tensordict_primer(self, n_agents: int | None = None) -> TensorDictPrimer:
        """Primer for ("agents", "recurrent_state_h"/"_c"), zeros of shape (n, 1, hidden).

        Built from ``LSTMModule.make_tensordict_primer()`` (its (num_layers, hidden) specs),
        with the agent dim prepended and the keys moved under "agents".
        """
        n = n_agents or self.n_agents
        if n is None:
            raise ValueError("n_agents is needed to build the recurrent-state primer")
        base = self.lstm.make_tensordict_primer()
        specs = {}
        for key, spec in base.primers.items(include_nested=True, leaves_only=True):
            key = key if isinstance(key, tuple) else (key,)
            specs[key[-1]] = Unbounded(shape=(n, *spec.shape), dtype=spec.dtype)
        # The agents group keeps its (n,) shape: a shapeless nested spec would flatten the env's
        # "agents" Composite to shape () when the primer merges into the observation spec.
        return TensorDictPrimer(Composite({AGENTS: Composite(specs, shape=(n,))}), expand_specs=True)


class TBDEPolicyNet(nn.Module):
    """Holds the trunk, optional LSTM and map head; ``td_module()`` chains them over keys."""

    def __init__(
        self,
        map_size=(222, 222),
        encoder: str = "transformer",
        memory: str = "lstm",
        mlp_hidden=(512, 512),
        lstm_hidden: int | None = None,
        n_agents: int | None = None,
        share_params: bool = False,
        head_kwargs: dict | None = None,
        distances: bool = False,
        **encoder_kwargs,
    ):
        super().__init__()
        if memory not in ("lstm", "none"):
            raise ValueError(f"memory must be 'lstm' or 'none', got {memory!r}")
        if not share_params and (n_agents is None or n_agents < 1):
            raise ValueError("n_agents (>= 1) is needed for one policy per robot; or set share_params=True")
        self.map_size = tuple(map_size)
        self.n_agents, self.share_params = n_agents, bool(share_params)
        self.distances = bool(distances)
        self.obs_keys = obs_keys(self.distances)
        self.trunk = PolicyTrunk(self.map_size, encoder, tuple(mlp_hidden), n_agents, share_params,
                                 self.distances, **encoder_kwargs)
        feat = self.trunk.out_dim
        self.lstm = None
        if memory == "lstm":
            self.lstm = AgentLSTM(feat, lstm_hidden or feat, n_agents=n_agents, shared=share_params)
            feat = lstm_hidden or feat
        head_kwargs = dict(head_kwargs or {})
        self.skip = bool(head_kwargs.pop("skip", False))
        distance_scale = float(head_kwargs.pop("skip_distance_scale", 1.0))
        if not distance_scale > 0:
            raise ValueError(f"model.head.skip_distance_scale must be > 0, got {distance_scale}")
        skip = self.trunk.channels.n_layers if self.skip else 0
        heads = AgentStack(lambda: MapHead(feat, self.map_size, skip_channels=skip, **head_kwargs), n_agents,
                           share_params, feature_dims=1)
        self.head = SkipHead(PolicyChannels(self.distances, distance_scale), heads) if self.skip else heads

    def td_module(self) -> TensorDictSequential:
        """TensorDictSequential writing ("agents", "logits") (and the LSTM keys)."""
        trunk = TensorDictModule(self.trunk, in_keys=self.obs_keys, out_keys=[EMBED_KEY])
        mods: list[TensorDictModuleBase] = [trunk]
        key = EMBED_KEY
        if self.lstm is not None:
            mods.append(self.lstm)
            key = MEMORY_KEY
        head_in = [key] + (self.obs_keys if self.skip else [])
        mods.append(TensorDictModule(self.head, in_keys=head_in, out_keys=[LOGITS_KEY]))
        return TensorDictSequential(*mods)

    def forward(self, *obs):
        """Feed-forward logits from the observation tensors in ``obs_keys`` order (memory="none"
        only; the LSTM runs through ``td_module``)."""
        if self.lstm is not None:
            raise RuntimeError("the LSTM policy runs on TensorDicts: use td_module() / make_policy()")
        z = self.trunk(*obs)
        return self.head(z, *obs) if self.skip else self.head(z)


def make_policy(map_size=(222, 222), encoder="transformer", memory="lstm", return_log_prob=False,
                **kwargs) -> ProbabilisticActor:
    """TBDE-Net actor: ``ProbabilisticActor`` over ``TBDEPolicyNet(...).td_module()``.

    Writes ("agents", "logits") and ("agents", "action") (cell index, masked to
    ("agents", "action_mask")); RANDOM interaction by default, argmax under DETERMINISTIC/MODE.
    ``actor.net`` is the ``TBDEPolicyNet``. kwargs go to ``TBDEPolicyNet``.
    """
    net = TBDEPolicyNet(map_size, encoder, memory, **kwargs)
    actor = ProbabilisticActor(
        net.td_module(),
        in_keys={"logits": LOGITS_KEY, "mask": MASK_KEY},
        out_keys=[ACTION_KEY],
        distribution_class=MaskedCategorical,
        return_log_prob=return_log_prob,
        log_prob_key=(AGENTS, "action_log_prob"),
        default_interaction_type=InteractionType.RANDOM,
    )
    # A plain attribute, not a registered submodule: its parameters are already inside the actor,
    # and registering them twice would duplicate them in optimisers and target copies.
    actor.__dict__["net"] = net
    return actor


def primer(policy: nn.Module, n_agents: int | None = None) -> TensorDictPrimer:
    """The env's TensorDictPrimer for ``policy``'s per-agent LSTM state (append with InitTracker)."""
    net = getattr(policy, "net", policy)
    lstm = net.lstm if isinstance(net, TBDEPolicyNet) else next(
        (m for m in policy.modules() if isinstance(m, AgentLSTM)), None)
    if lstm is None:
        raise ValueError("policy has no LSTM")
    return lstm.make_tensordict_primer(n_agents)
