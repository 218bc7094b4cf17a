"""TBDE-Net's centralised critic (paper 4.2, Figure 4): per-agent Q(s, a_1..a_n)."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from tbde.envs.keys import (
    ACTION,
    ACTION_MASK,
    GLOBAL_MAP,
    GOAL_DISTANCE,
    STATE_ACTION_VALUE,
    STATE_CELLS,
    STATE_GOALS,
    TARGET_DISTANCE,
)
from tbde.networks.agents import AgentStack
from tbde.networks.channels import CriticChannels
from tbde.networks.encoders import make_encoder
from tbde.networks.layers import make_mlp

CRITIC_IN_KEYS = [GLOBAL_MAP, STATE_CELLS, STATE_GOALS, ACTION_MASK, ACTION]
#: The travel feature's unit, in cells (1 m at 0.1 m per cell): a few units on the small maps, so
#: its weights move at Adam's step size per unit of Q, which paths over the map side would not.
TRAVEL_UNIT_CELLS = 10.0


def critic_in_keys(distances: bool = False, action_key=ACTION) -> list:
    """The critic's keys in ``TBDECritic.forward``'s order (the action last)."""
    extra = [TARGET_DISTANCE, GOAL_DISTANCE] if distances else []
    return CRITIC_IN_KEYS[:-1] + extra + [action_key]


def action_features(actions: torch.Tensor, cells: torch.Tensor, map_size, target_distance=None,
                    goal_distance=None) -> torch.Tensor:
    """(..., 5 n) features of the joint action (6 n with distances), differentiable in float
    (relaxed) actions.

    For each robot j: its action cell's (row / H, col / W), the offset from its own cell
    ((row - r_j) / H, (col - c_j) / W), and whether it acted. Float actions (..., n, H*W) give the
    expected coordinates under the (straight-through one-hot) action, so the critic's gradient
    tells the actor in which direction its choice should move; a non-acting robot (cell index -1,
    or an all-zero float row) contributes zeros.

    With ``target_distance`` (..., n, H*W) and ``goal_distance`` (..., n, 1) (path lengths in
    cells, ``ExplorationEnv(distances=True)``): also the path robot j will travel, in
    ``TRAVEL_UNIT_CELLS``: to its chosen cell if it acted (the expected length under a float action,
    so the gradient favours every shorter target at once), else to the goal it keeps.
    """
    h, w = map_size
    relaxed = actions.is_floating_point() and actions.shape[-1] == h * w
    if relaxed:
        rows = torch.arange(h, device=actions.device, dtype=actions.dtype).repeat_interleave(w) / h
        cols = torch.arange(w, device=actions.device, dtype=actions.dtype).repeat(h) / w
        acted = actions.sum(-1)
        pos = torch.stack([actions @ rows, actions @ cols], -1)
    else:
        a = actions.long()
        acted = (a >= 0).to(torch.float32)
        a = a.clamp(min=0)
        pos = torch.stack([torch.div(a, w, rounding_mode="floor") / h, (a % w) / w], -1).to(torch.float32)
        pos = pos * acted.unsqueeze(-1)
    own = cells.to(pos.dtype) / torch.tensor([h, w], dtype=pos.dtype, device=pos.device)
    offset = (pos - own) * acted.unsqueeze(-1)
    feats = [pos, offset, acted.unsqueeze(-1)]
    if target_distance is not None:
        d = target_distance.to(pos.dtype)
        if relaxed:
            chosen = (actions * d).sum(-1)
        else:
            chosen = d.gather(-1, actions.long().clamp(min=0).unsqueeze(-1)).squeeze(-1) * acted
        travel = chosen + (1.0 - acted) * goal_distance.to(pos.dtype).squeeze(-1)
        feats.append((travel / TRAVEL_UNIT_CELLS).unsqueeze(-1))
    return torch.cat(feats, -1).flatten(-2)


class TBDECritic(nn.Module):
    """CriticChannels (8 layers) -> own encoder -> MLP (as the policy's) -> critic-head MLP -> 1.

    ``forward(global_map, cells, goals, action_mask, actions)`` -> (..., n, 1); ``actions`` are
    cell indices (..., n) or per-agent distributions (..., n, H*W) (see ``CriticChannels``).

    How the critic sees the actions (MADDPG: every robot's): the joint-action map layer of
    ``CriticChannels`` (ones at the chosen cells, as the paper's action-distribution layer) and,
    with ``action_features=True`` (default), ``action_features`` concatenated to the encoder's
    output: each robot's chosen cell and its offset from that robot. A one-cell map layer reaches
    the encoder through per-pixel weights only, so its gradient with respect to other cells is
    uninformative until every pixel's weight is learned; the coordinates give a smooth one at once.

    ``linear_travel=True`` (needs ``distances`` and ``action_features``; not in the paper) adds
    ``sum_j w_ij travel_j`` to ``Q_i``: a learned linear term (weights start at 0) in every robot's
    travel feature, beside the MLP. Its slope is the same in every state, so once it is negative
    the actor's gradient favours shorter targets everywhere, which the MLP alone does not
    reliably learn in a short run (measured: docs/results.md).
    """

    def __init__(
        self,
        map_size=(222, 222),
        encoder="transformer",
        mlp_hidden=(512, 512),
        head_hidden=(256,),
        n_agents: int | None = None,
        share_params: bool = False,
        action_features: bool = True,
        distances: bool = False,
        linear_travel: bool = False,
        **encoder_kwargs,
    ):
        super().__init__()
        if not share_params and (n_agents is None or n_agents < 1):
            raise ValueError("n_agents (>= 1) is needed for one critic per robot; or set share_params=True")
        if action_features and (n_agents is None or n_agents < 1):
            raise ValueError("n_agents (>= 1) is needed for the critic's action features")
        self.map_size = tuple(map_size)
        self.distances = bool(distances)
        self.channels = CriticChannels(self.distances)
        self.use_action_features = bool(action_features)
        extra = (5 + int(self.distances)) * n_agents if action_features else 0

        def encoder_copy():
            return make_encoder(encoder, self.channels.n_layers, self.map_size, **encoder_kwargs)

        # One critic per robot (MADDPG), each on its own 8-layer stack; or one shared.
        self.encoders = AgentStack(encoder_copy, n_agents, share_params, feature_dims=3)
        enc_dim = self.encoders[0].out_dim
        feat = mlp_hidden[-1] if mlp_hidden else enc_dim + extra

        def head_copy():
            return nn.Sequential(
                make_mlp(enc_dim + extra, tuple(mlp_hidden)),
                make_mlp(feat, tuple(head_hidden)),
                nn.Linear(head_hidden[-1] if head_hidden else feat, 1),
            )

        self.heads = AgentStack(head_copy, n_agents, share_params, feature_dims=1)
        self.linear_travel = None
        if linear_travel:
            if not (self.distances and self.use_action_features):
                raise ValueError("linear_travel needs distances=True and action_features=True (it reads "
                                 "the travel action feature)")

            def travel_copy():
                lin = nn.Linear(n_agents, 1, bias=False)
                nn.init.zeros_(lin.weight)  # starts as the plain critic
                return lin

            self.linear_travel = AgentStack(travel_copy, n_agents, share_params, feature_dims=1)

    def forward(self, global_map, cells, goals, action_mask, *rest) -> torch.Tensor:
        """``rest``: (target_distance, goal_distance, actions) with distances, else (actions,)."""
        *dist, actions = rest
        if len(dist) != 2 * int(self.distances):
            raise ValueError(f"TBDECritic(distances={self.distances}) takes "
                             f"{'target_distance, goal_distance, ' if self.distances else ''}actions after "
                             f"action_mask; got {len(rest)} tensors")
        target_distance, goal_distance = dist if dist else (None, None)
        z = self.encoders(self.channels(global_map, cells, goals, action_mask, actions, target_distance))
        if not self.use_action_features:
            return self.heads(z)
        f = action_features(actions, cells, self.map_size, target_distance, goal_distance)
        z = torch.cat([z, f.unsqueeze(-2).expand(*z.shape[:-1], f.shape[-1])], -1)
        q = self.heads(z)
        if self.linear_travel is not None:  # + sum_j w_ij travel_j: travel is each robot's last feature
            travel = f.unflatten(-1, (cells.shape[-2], -1))[..., -1]
            q = q + self.linear_travel(travel.unsqueeze(-2).expand(*q.shape[:-1], travel.shape[-1]))
        return q


def make_critic(
    map_size=(222, 222), encoder="transformer", action_key=ACTION, **kwargs
) -> TensorDictModule:
    """TensorDictModule writing ("agents", "state_action_value") (..., n, 1)."""
    net = TBDECritic(map_size, encoder, **kwargs)
    in_keys = critic_in_keys(net.distances, action_key)
    return TensorDictModule(net, in_keys=in_keys, out_keys=[STATE_ACTION_VALUE])
