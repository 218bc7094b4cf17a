"""Small building blocks shared by the policy and the critic."""

from __future__ import annotations

import torch
from torch import nn


def make_mlp(in_dim: int, hidden: tuple[int, ...], activate_last: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, h in enumerate(hidden):
        layers.append(nn.Linear(in_dim, h))
        if activate_last or i < len(hidden) - 1:
            layers.append(nn.ReLU())
        in_dim = h
    return nn.Sequential(*layers)


def flatten_lead(x: torch.Tensor, n_trailing: int):
    lead = x.shape[: x.dim() - n_trailing]
    return x.reshape(-1, *x.shape[x.dim() - n_trailing :]), lead


def scatter_to_cells(values: torch.Tensor, cells: torch.Tensor, valid: torch.Tensor, size: int
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """(values at their cells, 0 elsewhere (..., size); True at the valid cells). Invalid entries go
    to a spare column that is cut off, so they never overwrite a real entry (cell 0 included)."""
    idx = torch.where(valid, cells, torch.full_like(cells, size))
    out = torch.zeros(*values.shape[:-1], size + 1, device=values.device, dtype=values.dtype)
    out = out.scatter(-1, idx, torch.where(valid, values, torch.zeros_like(values)))
    hit = torch.zeros(*valid.shape[:-1], size + 1, device=valid.device, dtype=torch.bool)
    hit = hit.scatter(-1, idx, valid)
    return out[..., :size], hit[..., :size]
