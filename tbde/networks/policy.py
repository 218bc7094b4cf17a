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

from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor

from tbde.envs.keys import (
    ACTION_MASK,
    CELL,
    DIRECTION_ACTION_MASK,
    EMBEDDING,
    LOCAL_MAP,
    LOGITS,
    MEMORY,
    SECTOR_CELLS,
    SECTOR_MASK,
    TARGET_DISTANCE,
    TEAMMATE_CELL,
    TEAMMATE_GOAL,
)
from tbde.networks.agents import AgentStack
from tbde.networks.channels import PolicyChannels
from tbde.networks.directions import DirectionHead
from tbde.networks.encoders import make_encoder
from tbde.networks.heads import MapHead, SkipHead
from tbde.networks.layers import make_mlp, masked_actor
from tbde.networks.memory import AgentLSTM

#: The actor's observation keys, in ``PolicyChannels.forward``'s order.
OBS_KEYS = [LOCAL_MAP, CELL, TEAMMATE_CELL, TEAMMATE_GOAL, ACTION_MASK]


def obs_keys(distances: bool = False) -> list:
    """The actor's observation keys, in ``PolicyChannels.forward``'s order."""
    return OBS_KEYS + [TARGET_DISTANCE] if distances else list(OBS_KEYS)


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
        action_head: str = "map",
        sectors: int = 8,
        **encoder_kwargs,
    ):
        super().__init__()
        if action_head not in ("map", "directions"):
            raise ValueError(f"action_head must be 'map' or 'directions', got {action_head!r}")
        self.action_head = action_head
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
        self.skip = bool(head_kwargs.pop("skip", False)) and action_head == "map"
        if action_head == "directions":  # DME-DRL: one logit per direction sector
            self.head = DirectionHead(feat, sectors, n_agents, share_params)
            return
        distance_scale = float(head_kwargs.pop("skip_distance_scale", 1.0))
        skip = self.trunk.channels.n_layers if self.skip else 0
        heads = AgentStack(lambda: MapHead(feat, self.map_size, skip_channels=skip, **head_kwargs), n_agents,
                           share_params, feature_dims=1)
        self.head = SkipHead(PolicyChannels(self.distances, distance_scale), heads) if self.skip else heads

    def td_module(self) -> TensorDictSequential:
        """TensorDictSequential writing ("agents", "logits") (and the LSTM keys)."""
        trunk = TensorDictModule(self.trunk, in_keys=self.obs_keys, out_keys=[EMBEDDING])
        mods: list[TensorDictModuleBase] = [trunk]
        key = EMBEDDING
        if self.lstm is not None:
            mods.append(self.lstm)
            key = MEMORY
        if self.action_head == "directions":
            mods.append(TensorDictModule(self.head, in_keys=[key, SECTOR_CELLS, SECTOR_MASK, ACTION_MASK],
                                         out_keys=[LOGITS, DIRECTION_ACTION_MASK]))
            return TensorDictSequential(*mods)
        head_in = [key] + (self.obs_keys if self.skip else [])
        mods.append(TensorDictModule(self.head, in_keys=head_in, out_keys=[LOGITS]))
        return TensorDictSequential(*mods)

    def forward(self, *obs):
        """Feed-forward logits from the observation tensors in ``obs_keys`` order (memory="none"
        only; the LSTM runs through ``td_module``)."""
        if self.lstm is not None or self.action_head != "map":
            raise RuntimeError("this policy runs on TensorDicts: use td_module() / make_policy()")
        z = self.trunk(*obs)
        return self.head(z, *obs) if self.skip else self.head(z)


def make_policy(map_size=(222, 222), encoder="transformer", memory="lstm", return_log_prob=False,
                **kwargs) -> ProbabilisticActor:
    """TBDE-Net actor: ``ProbabilisticActor`` over ``TBDEPolicyNet(...).td_module()``.

    Writes ("agents", "logits") and ("agents", "action") (cell index, masked to
    ("agents", "action_mask")); RANDOM interaction by default, argmax under DETERMINISTIC/MODE.
    kwargs go to ``TBDEPolicyNet``; the actor holds its parts (find them with ``actor.modules()``,
    its LSTM with ``tbde.networks.memory.find_lstm``).
    """
    net = TBDEPolicyNet(map_size, encoder, memory, **kwargs)
    mask = DIRECTION_ACTION_MASK if net.action_head == "directions" else ACTION_MASK
    return masked_actor(net.td_module(), mask, return_log_prob)


def policy_sectors(actor: nn.Module) -> int:
    """The direction sectors a policy scores (``ExplorationEnv(sectors=...)``; 0: not DME-DRL's head)."""
    return next((m.n_sectors for m in actor.modules() if isinstance(m, DirectionHead)), 0)


def uses_distances(actor: nn.Module) -> bool:
    """Whether a policy reads the planner's path lengths (``ExplorationEnv(distances=True)``)."""
    return TARGET_DISTANCE in actor.in_keys
