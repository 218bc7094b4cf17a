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
