"""A uniform random policy over each robot's frontier targets (reads the mask from the data)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from tbde.envs.keys import ACTION, ACTION_MASK


class MaskedRandomPolicy(TensorDictModuleBase):
    """Uniform over each agent's ``action_mask`` (any batch shape); writes ("agents", "action").

    Unlike torchrl's RandomPolicy (which samples a clone of the action spec), it reads the mask
    from the data, so it works under ParallelEnv and collectors. `seed` seeds its own generator.
    """

    def __init__(self, seed: int | None = None, mask_key=ACTION_MASK, action_key=ACTION):
        super().__init__()
        self.in_keys = [mask_key]
        self.out_keys = [action_key]
        self.generator = torch.Generator()
        if seed is not None:
            self.generator.manual_seed(seed)
        else:
            self.generator.seed()

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        mask = tensordict.get(self.in_keys[0])
        flat = mask.reshape(-1, mask.shape[-1]).to("cpu", torch.bool)
        # One uniform draw per row among its True entries (multinomial over H*W floats is 20x slower).
        rows, cols = flat.nonzero(as_tuple=True)  # row-major: rows ascending
        counts = torch.bincount(rows, minlength=flat.shape[0])
        if bool((counts == 0).any()):
            raise ValueError(f"{self.in_keys[0]} has a row with no True entry")
        starts = torch.cumsum(counts, 0) - counts
        u = torch.rand(flat.shape[0], generator=self.generator)
        pick = torch.minimum((u * counts).long(), counts - 1)
        action = cols[starts + pick].reshape(mask.shape[:-1])
        tensordict.set(self.out_keys[0], action.to(mask.device))
        return tensordict


def masked_action_ok(mask: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """bool (..., n): whether each agent's action is True in its mask."""
    return mask.gather(-1, action.unsqueeze(-1).long()).squeeze(-1)
