"""The frontier-candidate policy and critic: attention over a robot's candidate goals (a pointer head).

A robot's k nearest frontier targets arrive as tokens (`tbde.world.candidate_tokens`); they attend to
map tokens (the robot's own map pooled to ``grid x grid`` patches, with its and its teammates'
last-heard positions) and to each other, and a pointer head gives one logit per candidate. The
logits are written over the map's cells (the env's action), so the MADDPG loss, the replay
buffer and the methods are the same as for the paper's pixel head. No layer is sized by the map
or the team: the same weights run on any map size and any team size (one copy for all robots).

The critic (training only) sees the server's view: the global map pooled the same way, every
robot's position and the features of the candidate each robot chose (the expected features
under a relaxed action), and gives each robot's Q.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor

from tbde.envs import keys
from tbde.networks.layers import make_mlp, masked_actor, scatter_to_cells
from tbde.world.candidate_tokens import N_FEATURES

MAP_CHANNELS = 5  # unknown, free, obstacle, own position, teammates' positions
UNKNOWN, OBSTACLE, FREE = 0, 100, 200


def _positions(grid: int, device) -> torch.Tensor:
    """(grid*grid, 2) normalised (row, col) centres of the pooled patches, in [0, 1]."""
    c = (torch.arange(grid, device=device, dtype=torch.float32) + 0.5) / grid
    return torch.stack(torch.meshgrid(c, c, indexing="ij"), -1).reshape(-1, 2)


def _point_layer(cells: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """(..., H, W) float: 1 at each valid (row, col) of ``cells`` (..., m, 2)."""
    valid = (cells[..., 0] >= 0) & (cells[..., 1] >= 0)
    idx = (cells[..., 0].clamp(0, h - 1) * w + cells[..., 1].clamp(0, w - 1)).long()
    out = torch.zeros(*cells.shape[:-2], h * w, device=cells.device)
    out = out.scatter_add(-1, idx, valid.float())  # out of place: GAE runs the critic under vmap
    return out.clamp(max=1.0).reshape(*cells.shape[:-2], h, w)


class MapTokens(nn.Module):
    """(..., H, W) uint8 map + own cell (..., 2) + others' cells (..., m, 2) -> (..., grid^2, d) tokens."""

    def __init__(self, d_model: int, grid: int):
        super().__init__()
        self.grid = grid
        self.proj = nn.Linear(MAP_CHANNELS, d_model)
        self.pos = make_mlp(2, (d_model, d_model), activate_last=False)

    def forward(self, grid_map, own, others):
        h, w = grid_map.shape[-2:]
        layers = [(grid_map == v).float() for v in (UNKNOWN, FREE, OBSTACLE)]
        layers += [_point_layer(own.unsqueeze(-2), h, w), _point_layer(others, h, w)]
        x = torch.stack(layers, -3)
        lead = x.shape[:-3]
        # adaptive pooling: patches of the same share of any map; max for positions (they are points)
        pooled = F.adaptive_avg_pool2d(x.reshape(-1, MAP_CHANNELS, h, w), self.grid)
        points = F.adaptive_max_pool2d(x[..., 3:, :, :].reshape(-1, 2, h, w), self.grid)
        pooled = torch.cat([pooled[:, :3], points], 1).flatten(2).transpose(1, 2)  # (B, g^2, C)
        tokens = self.proj(pooled) + self.pos(_positions(self.grid, x.device))
        return tokens.reshape(*lead, self.grid * self.grid, -1)


def _decoder(d_model: int, n_heads: int, hidden: int, n_layers: int) -> nn.TransformerDecoder:
    """Query tokens that attend to each other and to the map tokens (no dropout: RL and cloning)."""
    layer = nn.TransformerDecoderLayer(d_model, n_heads, dim_feedforward=hidden, dropout=0.0,
                                       batch_first=True)
    return nn.TransformerDecoder(layer, n_layers)


def _flat(x: torch.Tensor, keep: int) -> tuple[torch.Tensor, torch.Size]:
    lead = x.shape[: x.dim() - keep]
    return x.reshape(-1, *x.shape[x.dim() - keep:]), lead


class CandidatePolicyNet(nn.Module):
    """``forward(local_map, cell, teammate_cell, feats, cand_cells, cand_mask)`` -> (logits over
    H*W cells, the candidates' action mask over H*W): the pointer head's logit at each candidate's
    cell, 0 elsewhere; the mask is True exactly on the candidate cells (a robot without candidates
    keeps the env's placeholder: its own cell)."""

    def __init__(self, d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                 hidden: int = 128):
        super().__init__()
        self.map_tokens = MapTokens(d_model, grid)
        self.cand = make_mlp(N_FEATURES + 2, (hidden, d_model), activate_last=False)
        self.decoder = _decoder(d_model, n_heads, hidden, n_layers)
        self.pointer = make_mlp(d_model, (hidden, 1), activate_last=False)

    def forward(self, local_map, cell, teammate_cell, feats, cand_cells, cand_mask):
        h, w = local_map.shape[-2:]
        n = teammate_cell.shape[-2]
        itself = torch.eye(n, dtype=torch.bool, device=cell.device).unsqueeze(-1)
        mem = self.map_tokens(local_map, cell, torch.where(itself, -1, teammate_cell))
        pos = torch.stack([(cand_cells // w).float() / h, (cand_cells % w).float() / w], -1)
        tok = self.cand(torch.cat([feats, pos * cand_mask.unsqueeze(-1)], -1))
        tok, lead = _flat(tok, 2)
        mem, _ = _flat(mem, 2)
        mask, _ = _flat(cand_mask, 1)
        # a robot that is not acting has no candidate: attend to a dummy one (its output is unused)
        pad = ~mask
        pad[:, 0] &= mask.any(-1)
        out = self.decoder(tok, mem, tgt_key_padding_mask=pad)
        scores = self.pointer(out).squeeze(-1).reshape(*lead, -1)  # (..., k)
        logits, action_mask = scatter_to_cells(scores, cand_cells, cand_mask, h * w)
        # a robot without candidates keeps the env's placeholder: its own cell
        none = ~cand_mask.any(-1, keepdim=True)
        own = (cell[..., 0] * w + cell[..., 1]).long().unsqueeze(-1)
        placeholder = torch.zeros_like(action_mask).scatter(-1, own, True) & none
        return logits, action_mask | placeholder


def chosen_features(actions: torch.Tensor, feats: torch.Tensor, cand_cells: torch.Tensor,
                    cand_mask: torch.Tensor) -> torch.Tensor:
    """(..., n, F + 1): each robot's chosen candidate's features and whether it acted.

    ``actions`` are cell indices (..., n) (-1: not acting) or relaxed one-hots (..., n, H*W), whose
    expected features keep the gradient to every candidate."""
    if actions.is_floating_point():
        p = actions.gather(-1, cand_cells.clamp(min=0)) * cand_mask.to(actions.dtype)
    else:
        p = ((cand_cells == actions.unsqueeze(-1)) & cand_mask & (actions.unsqueeze(-1) >= 0)).float()
    acted = p.sum(-1, keepdim=True)
    return torch.cat([(p.unsqueeze(-1) * feats).sum(-2), acted], -1)


class CandidateCritic(nn.Module):
    """``forward(global_map, cells, feats, cand_cells, cand_mask, actions)`` -> Q (..., n, 1).

    Robot tokens (the chosen candidate's features, acted, position) attend to the global map's
    tokens and to each other; one shared head reads each robot's token."""

    def __init__(self, d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                 hidden: int = 128):
        super().__init__()
        self.map_tokens = MapTokens(d_model, grid)
        self.robot = make_mlp(N_FEATURES + 1 + 2, (hidden, d_model), activate_last=False)
        self.decoder = _decoder(d_model, n_heads, hidden, n_layers)
        self.head = make_mlp(d_model, (hidden, 1), activate_last=False)

    def forward(self, global_map, cells, feats, cand_cells, cand_mask, actions):
        h, w = global_map.shape[-2:]
        none = torch.full_like(cells[..., :1, :], -1)
        mem = self.map_tokens(global_map, none[..., 0, :], cells)
        pos = cells.float() / torch.tensor([h, w], device=cells.device, dtype=torch.float32)
        tok = self.robot(torch.cat([chosen_features(actions, feats, cand_cells, cand_mask), pos], -1))
        tok, lead = _flat(tok, 2)
        mem, _ = _flat(mem, 2)
        n = tok.shape[1]
        return self.head(self.decoder(tok, mem)).reshape(*lead, n, 1)


class CandidateValue(nn.Module):
    """``forward(global_map, cells, goals, acting, coverage, time_s)`` -> V (..., n, 1), PPO's
    centralised value: robot tokens (position, goal, acting) with the team's true coverage and the
    clock (privileged: the coverage is measured on the ground truth) attend to the global map's
    tokens and to each other; one shared head reads each robot's token."""

    def __init__(self, d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                 hidden: int = 128):
        super().__init__()
        self.map_tokens = MapTokens(d_model, grid)
        self.robot = make_mlp(8, (hidden, d_model), activate_last=False)
        self.decoder = _decoder(d_model, n_heads, hidden, n_layers)
        self.head = make_mlp(d_model, (hidden, 1), activate_last=False)

    def forward(self, global_map, cells, goals, acting, coverage, time_s):
        h, w = global_map.shape[-2:]
        none = torch.full_like(cells[..., :1, :], -1)
        mem = self.map_tokens(global_map, none[..., 0, :], cells)
        scale = torch.tensor([h, w], device=cells.device, dtype=torch.float32)
        has_goal = (goals[..., :1] >= 0).float()
        n = cells.shape[-2]
        team = torch.cat([coverage, time_s / 100.0], -1).unsqueeze(-2).expand(*cells.shape[:-1], 2)
        tok = self.robot(torch.cat([cells.float() / scale, goals.clamp(min=0).float() / scale * has_goal,
                                    has_goal, acting.float(), team], -1))
        tok, lead = _flat(tok, 2)
        mem, _ = _flat(mem, 2)
        return self.head(self.decoder(tok, mem)).reshape(*lead, n, 1)


def make_candidate_value(d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                         hidden: int = 128) -> TensorDictModule:
    """PPO's centralised value critic as a TensorDictModule writing ("agents", "state_value")."""
    return TensorDictModule(
        CandidateValue(d_model, n_heads, n_layers, grid, hidden),
        in_keys=[keys.GLOBAL_MAP, keys.STATE_CELLS, keys.STATE_GOALS, keys.ACTING, keys.METRIC_COVERAGE,
                 keys.METRIC_TIME_S],
        out_keys=[keys.STATE_VALUE],
    )


def make_candidate_actor_critic(d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                                hidden: int = 128):
    """(actor, critic) as TorchRL modules: `make_candidate_actor` and `make_candidate_critic`."""
    actor = make_candidate_actor(d_model, n_heads, n_layers, grid, hidden)
    return actor, make_candidate_critic(d_model, n_heads, n_layers, grid, hidden)


def make_candidate_actor(d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                         hidden: int = 128) -> ProbabilisticActor:
    """A ProbabilisticActor: a masked categorical over the candidate cells (argmax under DETERMINISTIC)."""
    net = CandidatePolicyNet(d_model, n_heads, n_layers, grid, hidden)
    obs = [keys.LOCAL_MAP, keys.CELL, keys.TEAMMATE_CELL, keys.CANDIDATE_FEATURES, keys.CANDIDATE_CELLS,
           keys.CANDIDATE_MASK]
    # return_log_prob: PPO's importance ratios need the behaviour policy's log-probability
    logits = TensorDictModule(net, in_keys=obs, out_keys=[keys.LOGITS, keys.CANDIDATE_ACTION_MASK])
    return masked_actor(logits, keys.CANDIDATE_ACTION_MASK, return_log_prob=True)


def make_candidate_critic(d_model: int = 64, n_heads: int = 4, n_layers: int = 2, grid: int = 8,
                          hidden: int = 128) -> TensorDictModule:
    """MADDPG's centralised critic as a TensorDictModule writing each robot's Q."""
    return TensorDictModule(
        CandidateCritic(d_model, n_heads, n_layers, grid, hidden),
        in_keys=[keys.GLOBAL_MAP, keys.STATE_CELLS, keys.CANDIDATE_FEATURES, keys.CANDIDATE_CELLS,
                 keys.CANDIDATE_MASK, keys.ACTION],
        out_keys=[keys.STATE_ACTION_VALUE],
    )
