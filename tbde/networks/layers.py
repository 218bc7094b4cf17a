"""Small building blocks shared by the policy and the critic."""

from __future__ import annotations

import torch
from tensordict.nn import InteractionType
from torch import nn
from torchrl.modules import MaskedCategorical, ProbabilisticActor

from tbde.envs.keys import ACTION, ACTION_LOG_PROB, LOGITS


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


def masked_actor(module, mask_key, return_log_prob: bool = False) -> ProbabilisticActor:
    """The policy over ``module``'s ("agents", "logits"): a masked categorical under ``mask_key``, writing
    ("agents", "action") (and its log-probability with ``return_log_prob``); it samples by default
    (RANDOM) and takes the argmax under DETERMINISTIC."""
    return ProbabilisticActor(
        module,
        in_keys={"logits": LOGITS, "mask": mask_key},
        out_keys=[ACTION],
        distribution_class=MaskedCategorical,
        return_log_prob=return_log_prob,
        log_prob_key=ACTION_LOG_PROB,
        default_interaction_type=InteractionType.RANDOM,
    )
