"""Input layers of TBDE-Net (paper 4.2, Figures 3 and 4), built from the env's compact keys.

Everything is vectorised (comparisons, ``scatter_add_``); leading batch dims are arbitrary and
the output lives on the input's device, dtype float32. Cells are (row, col); -1 means unknown.
"""

from __future__ import annotations

import torch
from torch import nn

UNKNOWN, OBSTACLE, FREE = 0, 100, 200

POLICY_LAYERS = (
    "unknown",
    "free",
    "obstacle",
    "own_position",
    "action_space",
    "teammate_positions",
    "teammate_targets",
)
CRITIC_LAYERS = (
    "unknown",
    "free",
    "obstacle",
    "own_position",
    "frontiers",
    "other_positions",
    "other_targets",
    "joint_action",
)


def distance_layer(target_distance: torch.Tensor, h: int, w: int, scale: float | None = None) -> torch.Tensor:
    """The planner's path lengths (cells) to the targets, times ``scale`` (None: over the longer side)."""
    d = target_distance.to(torch.float32)
    return d / max(h, w) if scale is None else d * scale


def _one_hot_cells(cells: torch.Tensor, valid: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Binary (..., H*W): 1 at every valid cell of ``cells`` (..., k, 2), summed over k then clipped."""
    idx = (cells[..., 0] * w + cells[..., 1]).clamp(0, h * w - 1).long()
    out = torch.zeros(*cells.shape[:-2], h * w, dtype=torch.float32, device=cells.device)
    out.scatter_add_(-1, idx, valid.to(torch.float32))
    return out.clamp_(max=1.0)


def _map_layers(grid: torch.Tensor) -> list[torch.Tensor]:
    return [(grid == v).to(torch.float32) for v in (UNKNOWN, FREE, OBSTACLE)]


def _valid(cells: torch.Tensor, h: int, w: int) -> torch.Tensor:
    r, c = cells[..., 0], cells[..., 1]
    return (r >= 0) & (c >= 0) & (r < h) & (c < w)


def _not_self(n: int, device) -> torch.Tensor:
    return ~torch.eye(n, dtype=torch.bool, device=device)


class PolicyChannels(nn.Module):
    """(..., n, 7, H, W) float32 from one robot's view (paper Figure 3).

    Layers: unknown, free, obstacle of the robot's local map; its own cell; its action space
    (the action mask); the last heard cells of the OTHER robots; their last heard goals
    (-1 entries skipped; robot i's own row of ``teammate_*`` is ignored).

    Inputs: ``local_map`` uint8 (..., n, H, W) (0 unknown / 100 obstacle / 200 free),
    ``cell`` (..., n, 2), ``teammate_cell`` and ``teammate_goal`` (..., n, n, 2),
    ``action_mask`` bool (..., n, H*W).

    ``distances=True`` (not in the paper) adds an 8th layer from ``target_distance`` (..., n, H*W):
    the planner's path length to each target cell (``distance_layer`` with ``distance_scale``),
    0 elsewhere.
    """

    def __init__(self, distances: bool = False, distance_scale: float | None = None):
        super().__init__()
        self.distances = bool(distances)
        self.distance_scale = distance_scale
        self.n_layers = len(POLICY_LAYERS) + int(self.distances)

    def forward(self, local_map, cell, teammate_cell, teammate_goal, action_mask, target_distance=None,
                agent=None):
        """``agent`` (R,): the robots' indices when the inputs are R rows picked out of the team (no agent
        dim: local_map (R, H, W), teammate_* (R, n, 2)), so that each row skips its own teammate entry."""
        h, w = local_map.shape[-2:]
        n = teammate_cell.shape[-2]
        lead = local_map.shape[:-2]
        own = _one_hot_cells(cell.unsqueeze(-2), _valid(cell, h, w).unsqueeze(-1), h, w)
        others = (_not_self(n, local_map.device) if agent is None
                  else agent.unsqueeze(-1) != torch.arange(n, device=local_map.device))
        mates = _one_hot_cells(teammate_cell, _valid(teammate_cell, h, w) & others, h, w)
        goals = _one_hot_cells(teammate_goal, _valid(teammate_goal, h, w) & others, h, w)
        flat = [own, action_mask.to(torch.float32), mates, goals]
        if self.distances:
            flat.append(distance_layer(_required(target_distance), h, w, self.distance_scale))
        layers = _map_layers(local_map) + [x.reshape(*lead, h, w) for x in flat]
        return torch.stack(layers, dim=-3)


def _required(target_distance):
    if target_distance is None:
        raise ValueError("these channels were built with distances=True: pass target_distance (the env's "
                         "('agents', 'observation', 'target_distance'), ExplorationEnv(distances=True))")
    return target_distance


class CriticChannels(nn.Module):
    """(..., n, 8, H, W) float32, one stack per agent, from the server's view (paper Figure 4).

    Layers: unknown, free, obstacle of the global map; agent i's cell; agent i's frontier
    positions (its action mask); the other robots' cells; the other robots' goals (-1 skipped);
    and the joint action layer.

    Joint action encoding (the paper's "action probability distribution information"; MADDPG's
    centralised critic sees every agent's action): the same layer for every agent i, equal to
    ``sum_j onehot(action_j)`` clipped to 1 when ``actions`` are cell indices (..., n) (so it has
    ones exactly at the chosen cells of all agents), or ``sum_j actions_j`` when ``actions`` is a
    float (..., n, H*W) tensor of per-agent distributions / one-hots (e.g. a Gumbel-softmax
    relaxation, so that the critic is differentiable w.r.t. the policy's output).

    Inputs: ``global_map`` uint8 (..., H, W); ``cells``, ``goals`` (..., n, 2); ``action_mask``
    bool (..., n, H*W); ``actions`` int (..., n) or float (..., n, H*W).

    ``distances=True`` adds a 9th layer: agent i's path lengths to its targets (``target_distance``
    (..., n, H*W), as ``PolicyChannels``).
    """

    def __init__(self, distances: bool = False):
        super().__init__()
        self.distances = bool(distances)
        self.n_layers = len(CRITIC_LAYERS) + int(self.distances)

    def forward(self, global_map, cells, goals, action_mask, actions, target_distance=None):
        h, w = global_map.shape[-2:]
        n = cells.shape[-2]
        lead = cells.shape[:-1]  # (..., n)
        maps = [x.unsqueeze(-3).expand(*lead, h, w) for x in _map_layers(global_map)]
        own = _one_hot_cells(cells.unsqueeze(-2), _valid(cells, h, w).unsqueeze(-1), h, w)
        others = _not_self(n, cells.device)  # [i, j]: j is another robot than i
        all_cells = cells.unsqueeze(-3).expand(*lead, n, 2)  # (..., i, j, 2)
        all_goals = goals.unsqueeze(-3).expand(*lead, n, 2)
        pos = _one_hot_cells(all_cells, _valid(all_cells, h, w) & others, h, w)
        tgt = _one_hot_cells(all_goals, _valid(all_goals, h, w) & others, h, w)
        if actions.is_floating_point() and actions.shape[-1] == h * w:
            joint = actions.to(torch.float32).sum(-2)
        else:
            a = actions.long()
            joint = torch.zeros(*a.shape[:-1], h * w, dtype=torch.float32, device=a.device)
            joint.scatter_add_(-1, a.clamp(0, h * w - 1), ((a >= 0) & (a < h * w)).to(torch.float32))
            joint = joint.clamp_(max=1.0)
        joint = joint.unsqueeze(-2).expand(*lead, h * w)
        flat = [own, action_mask.to(torch.float32), pos, tgt, joint]
        if self.distances:
            flat.append(distance_layer(_required(target_distance), h, w))
        layers = maps + [x.reshape(*lead, h, w) for x in flat]
        return torch.stack(layers, dim=-3)
