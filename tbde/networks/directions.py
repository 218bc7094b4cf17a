"""DME-DRL's direction head (He et al. 2020): the policy's features -> one logit per direction sector.

The env gives each acting robot its sectors' nearest targets (`tbde.world.sectors`); the head
writes each sector's logit at its target's cell and an action mask that is True exactly on those
cells, so the masked categorical over the cells is the masked categorical over the sectors that
hold a target, and the env, the MADDPG loss, the replay and the methods treat the action as any
other cell. A robot without sectors (not acting) keeps the env's placeholder mask.
"""

from __future__ import annotations

import torch
from torch import nn

from tbde.networks.agents import AgentStack
from tbde.networks.layers import scatter_to_cells


def sector_logits_to_cells(scores: torch.Tensor, sector_cells: torch.Tensor, sector_mask: torch.Tensor,
                           action_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(logits (..., H*W), mask (..., H*W)) from per-sector scores (..., S); ``action_mask`` is the
    env's (it gives H*W, and the placeholder of a robot without sectors)."""
    size = action_mask.shape[-1]
    logits, mask = scatter_to_cells(scores, sector_cells, sector_mask, size)
    none = ~sector_mask.any(-1, keepdim=True)
    return logits, mask | (action_mask & none)


class DirectionHead(nn.Module):
    """``forward(x, sector_cells, sector_mask, action_mask)`` -> (logits, mask) over the H*W cells:
    a Linear from the features (..., n, d) to ``n_sectors`` scores, one copy per robot or shared."""

    def __init__(self, in_dim: int, n_sectors: int, n_agents: int | None, shared: bool):
        super().__init__()
        if n_sectors < 1:
            raise ValueError(f"n_sectors must be >= 1, got {n_sectors}")
        self.n_sectors = n_sectors
        self.linear = AgentStack(lambda: nn.Linear(in_dim, n_sectors), n_agents, shared, feature_dims=1)

    def forward(self, x, sector_cells, sector_mask, action_mask):
        if sector_cells.shape[-1] != self.n_sectors:
            raise ValueError(f"this head has {self.n_sectors} sectors; the observation has "
                             f"{sector_cells.shape[-1]} (the env's sectors= must match model.sectors)")
        return sector_logits_to_cells(self.linear(x), sector_cells, sector_mask, action_mask)
