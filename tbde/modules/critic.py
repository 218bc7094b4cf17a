"""TBDE-Net's centralised critic (paper 4.2, Figure 4): per-agent Q(s, a_1..a_n)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from tbde.modules.agents import AgentStack
from tbde.modules.channels import CriticChannels
from tbde.modules.mfe import make_encoder
from tbde.modules.policy import AGENTS, make_mlp

CRITIC_IN_KEYS = [
    ("state", "global_map"),
    ("state", "cells"),
    ("state", "goals"),
    (AGENTS, "action_mask"),
    (AGENTS, "action"),
]
VALUE_KEY = (AGENTS, "state_action_value")


class TBDECritic(nn.Module):
    """CriticChannels (8 layers) -> own encoder -> MLP (as the policy's) -> critic-head MLP -> 1.

    ``forward(global_map, cells, goals, action_mask, actions)`` -> (..., n, 1); ``actions`` are
    cell indices (..., n) or per-agent distributions (..., n, H*W) (see ``CriticChannels``).
    """

    def __init__(self, map_size=(222, 222), encoder="transformer", mlp_hidden=(512, 512),
                 head_hidden=(256,), n_agents: int | None = None, share_params: bool = False,
                 **encoder_kwargs):
        super().__init__()
        if not share_params and (n_agents is None or n_agents < 1):
            raise ValueError("n_agents (>= 1) is needed for one critic per robot; or set share_params=True")
        self.channels = CriticChannels()

        def tower():
            enc = make_encoder(encoder, CriticChannels.n_layers, tuple(map_size), **encoder_kwargs)
            feat = mlp_hidden[-1] if mlp_hidden else enc.out_dim
            head = nn.Linear(head_hidden[-1] if head_hidden else feat, 1)
            mlp = make_mlp(enc.out_dim, tuple(mlp_hidden))
            return nn.Sequential(enc, mlp, make_mlp(feat, tuple(head_hidden)), head)

        # One critic per robot (MADDPG), each on its own 8-layer stack; or one shared.
        self.towers = AgentStack(tower, n_agents, share_params, feature_dims=3)

    def forward(self, global_map, cells, goals, action_mask, actions) -> torch.Tensor:
        return self.towers(self.channels(global_map, cells, goals, action_mask, actions))


def make_critic(map_size=(222, 222), encoder="transformer", action_key=(AGENTS, "action"),
                **kwargs) -> TensorDictModule:
    """TensorDictModule writing ("agents", "state_action_value") (..., n, 1)."""
    in_keys = CRITIC_IN_KEYS[:-1] + [action_key]
    return TensorDictModule(TBDECritic(map_size, encoder, **kwargs), in_keys=in_keys, out_keys=[VALUE_KEY])
