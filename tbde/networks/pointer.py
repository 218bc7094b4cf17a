"""TBDE-Net's pointer head over frontier targets (``model=tbde model.head_type=pointer``; issue 22).

The paper's parts (section 4.3, Figure 3) with the frontier mask as the action set, without a pixel
deconvolution over every cell:

1. ``PointerTrunk``: observation -> ``PolicyChannels`` (7 layers) -> ``TransformerMFE`` with
   ``pool="none"``: the un-pooled token grid ("agents", "patch_tokens") (..., n, grid^2, d_model),
   and an MLP over their mean (or their concatenation, ``pool="flatten"``) -> ("agents", "embedding").
2. ``AgentLSTM`` (memory="lstm"): advances on the robot's own decisions -> ("agents", "memory").
3. ``PointerHead``: each of the robot's k frontier candidates (the env's candidate tokens,
   ``ExplorationEnv(candidates=k)``) is scored by an MLP over [the patch token whose patch holds the
   candidate's cell, the embedded candidate features and normalised cell, the LSTM output] -> one
   logit per candidate, written at its cell (0 elsewhere), with the candidate action mask over the
   cells (True exactly on the candidates; a robot without candidates keeps the env's placeholder, its
   own cell), as `tbde.networks.candidate_ranker` does, so the loss, replay and methods are unchanged.
4. ``ProbabilisticActor`` with ``MaskedCategorical`` under ("agents", "candidate_action_mask"): the
   masked categorical over the candidates is the frontier masking; padding is never drawn.

Sizes: the MFE resamples a map of another size to the one it was built for (``resample``), so with
``share_params`` one copy of the weights runs any map size and team size; nothing else is sized by
the map or the team.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor

from tbde.envs.keys import (
    CANDIDATE_ACTION_MASK,
    CANDIDATE_CELLS,
    CANDIDATE_FEATURES,
    CANDIDATE_MASK,
    CELL,
    EMBEDDING,
    LOCAL_MAP,
    LOGITS,
    MEMORY,
    PATCH_TOKENS,
)
from tbde.networks.agents import AgentStack, on_rows
from tbde.networks.channels import PolicyChannels
from tbde.networks.layers import make_mlp, masked_actor, scatter_to_cells
from tbde.networks.memory import AgentLSTM
from tbde.networks.mfe import TransformerMFE, cell_token
from tbde.world.candidate_tokens import N_FEATURES


class PointerTrunk(nn.Module):
    """Observation -> 7 channels (8 with ``distances``) -> MFE token grid; MLP(pooled tokens).

    ``forward(*obs)`` -> (embedding (..., n, mlp_hidden[-1]), tokens (..., n, grid^2, d_model))."""

    def __init__(self, map_size, mlp_hidden, n_agents, shared, distances, d_model, n_layers, n_heads,
                 grid, pool="mean"):
        super().__init__()
        self.channels = PolicyChannels(distances)
        self.pool = pool
        self.encoders = AgentStack(
            lambda: TransformerMFE(self.channels.n_layers, tuple(map_size), grid, d_model, n_layers, n_heads,
                                   pool="none", resample=True), n_agents, shared, feature_dims=3)
        width = d_model * grid * grid if pool == "flatten" else d_model
        self.mlps = AgentStack(lambda: make_mlp(width, tuple(mlp_hidden)), n_agents, shared, feature_dims=1)
        self.out_dim = mlp_hidden[-1] if mlp_hidden else width

    @property
    def mfe(self) -> TransformerMFE:
        return self.encoders[0]

    def forward(self, *obs):
        if self.encoders.rows is not None and self.encoders.shared:
            return self._deciding_rows(self.encoders.rows, obs)
        tokens = self.encoders(self.channels(*obs))
        return self.mlps(self._pooled(tokens)), tokens

    def _pooled(self, tokens):
        return tokens.flatten(-2) if self.pool == "flatten" else tokens.mean(-2)

    def _deciding_rows(self, rows: torch.Tensor, obs):
        """Under `only_rows`: the channels too (the largest tensors) on the deciding rows alone, zeros for
        the others; ``rows`` bool (..., n) over the observations' leading dims."""
        n = rows.shape[-1]

        def trunk(*picked_obs_and_index):
            *picked, index = picked_obs_and_index
            tokens = self.encoders[0](self.channels(*picked, agent=index % n))
            return self.mlps[0](self._pooled(tokens)), tokens

        return on_rows(trunk, obs, rows, with_index=True)


class PointerScores(nn.Module):
    """One robot's logits over its candidates: MLP([token at the cell, MLP(features, cell), memory])."""

    def __init__(self, d_model: int, mem_dim: int, hidden: int):
        super().__init__()
        self.cand = make_mlp(N_FEATURES + 2, (hidden,))
        self.score = nn.Sequential(make_mlp(d_model + hidden + mem_dim, (hidden,)), nn.Linear(hidden, 1))

    def forward(self, tokens, memory, feats, pos, token_idx):
        """tokens (..., T, d), memory (..., m), feats (..., k, F), pos (..., k, 2), token_idx (..., k)."""
        at = tokens.gather(-2, token_idx.unsqueeze(-1).expand(*token_idx.shape, tokens.shape[-1]))
        c = self.cand(torch.cat([feats, pos], -1))
        m = memory.unsqueeze(-2).expand(*c.shape[:-1], memory.shape[-1])
        return self.score(torch.cat([at, c, m], -1)).squeeze(-1)


class PointerHead(nn.Module):
    """``forward(tokens, memory, feats, cand_cells, cand_mask, cell, local_map)`` -> (logits over H*W
    cells, the candidate action mask over H*W); ``local_map`` gives the map's size only."""

    def __init__(self, mfe: TransformerMFE, mem_dim: int, hidden: int, n_agents, shared: bool):
        super().__init__()
        self.grid, self.built_size = mfe.grid, tuple(mfe.map_size)  # the MFE's cell -> token rule
        self.scores = AgentStack(lambda: PointerScores(mfe.out_dim, mem_dim, hidden), n_agents, shared,
                                 feature_dims=2)

    def forward(self, tokens, memory, feats, cand_cells, cand_mask, cell, local_map):
        h, w = local_map.shape[-2:]
        safe = cand_cells.clamp(min=0)
        rows, cols = torch.div(safe, w, rounding_mode="floor"), safe % w
        idx = cell_token(rows, cols, (h, w), self.built_size, self.grid)
        pos = torch.stack([rows.float() / h, cols.float() / w], -1) * cand_mask.unsqueeze(-1)
        scores = self.scores(tokens, memory, feats, pos, idx)  # (..., n, k)
        logits, action_mask = scatter_to_cells(scores, cand_cells, cand_mask, h * w)
        none = ~cand_mask.any(-1, keepdim=True)  # no candidate (not acting): the env's placeholder
        own = (cell[..., 0] * w + cell[..., 1]).long().unsqueeze(-1)
        placeholder = torch.zeros_like(action_mask).scatter(-1, own, True) & none
        return logits, action_mask | placeholder


class TBDEPointerNet(nn.Module):
    """Holds the trunk, optional LSTM and pointer head; ``td_module()`` chains them over keys."""

    def __init__(self, map_size=(222, 222), memory="lstm", mlp_hidden=(512, 512), lstm_hidden=None,
                 n_agents=None, share_params=False, distances=False, d_model=512, n_layers=4, n_heads=8,
                 grid=3, pool="mean", hidden: int | None = None):
        super().__init__()
        if memory not in ("lstm", "none"):
            raise ValueError(f"memory must be 'lstm' or 'none', got {memory!r}")
        if not share_params and (n_agents is None or n_agents < 1):
            raise ValueError("n_agents (>= 1) is needed for one policy per robot; or set share_params=True")
        from tbde.networks.policy import obs_keys  # the pixel policy's observation order

        self.obs_keys = obs_keys(distances)
        self.trunk = PointerTrunk(map_size, mlp_hidden, n_agents, share_params, distances, d_model, n_layers,
                                  n_heads, grid, pool)
        feat = self.trunk.out_dim
        self.lstm = None
        if memory == "lstm":
            self.lstm = AgentLSTM(feat, lstm_hidden or feat, n_agents=n_agents, shared=share_params)
            feat = lstm_hidden or feat
        self.head = PointerHead(self.trunk.mfe, feat, hidden or feat, n_agents, share_params)

    def td_module(self) -> TensorDictSequential:
        mods: list[TensorDictModuleBase] = [
            TensorDictModule(self.trunk, in_keys=self.obs_keys, out_keys=[EMBEDDING, PATCH_TOKENS])]
        key = EMBEDDING
        if self.lstm is not None:
            mods.append(self.lstm)
            key = MEMORY
        mods.append(TensorDictModule(
            self.head, in_keys=[PATCH_TOKENS, key, CANDIDATE_FEATURES, CANDIDATE_CELLS, CANDIDATE_MASK, CELL,
                                LOCAL_MAP], out_keys=[LOGITS, CANDIDATE_ACTION_MASK]))
        return TensorDictSequential(*mods)


def make_pointer_policy(map_size=(222, 222), memory="lstm", return_log_prob=False, **kwargs
                        ) -> ProbabilisticActor:
    """TBDE-Net with the pointer head: a masked categorical over the robot's candidate cells
    (RANDOM interaction by default, argmax under DETERMINISTIC). kwargs go to ``TBDEPointerNet``."""
    return masked_actor(TBDEPointerNet(map_size, memory, **kwargs).td_module(), CANDIDATE_ACTION_MASK,
                        return_log_prob)


def is_pointer_policy(actor: nn.Module) -> bool:
    """Whether ``actor`` is TBDE-Net with the pointer head."""
    return any(isinstance(m, PointerHead) for m in actor.modules())
