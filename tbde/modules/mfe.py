"""TBDE-Net's map feature extractor: a Transformer over map patches (paper 4.2, Figure 3).

Both take (..., C, H, W) float maps and return (..., out_dim) features; ``out_dim`` is an
attribute so heads can be sized from it.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from tbde.modules.layers import flatten_lead


def sinusoidal_embedding(n_positions: int, d_model: int) -> torch.Tensor:
    """Fixed (n_positions, d_model) sinusoidal position embedding (Vaswani et al.); odd d ok."""
    pos = torch.arange(n_positions, dtype=torch.float32).unsqueeze(1)
    div = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(10000.0) / d_model))
    pe = torch.zeros(n_positions, d_model)
    pe[:, 0::2] = torch.sin(pos * div)
    pe[:, 1::2] = torch.cos(pos * div[: d_model // 2])
    return pe


class TransformerMFE(nn.Module):
    """Grid-patch Transformer encoder.

    The map is zero-padded at the bottom/right to a multiple of ``grid`` and cut into
    ``grid x grid`` patches (74 x 74 for 222 x 222 and grid 3), each flattened and mapped by one
    shared ``nn.Linear(C * ph * pw, d_model)``; fixed sinusoidal position embeddings (row-major
    patch order) are added; then ``n_layers`` ``nn.TransformerEncoderLayer`` (batch_first,
    **pre-norm**: LayerNorm before attention / feed-forward, ReLU, ff width 4 * d_model) and a
    final LayerNorm. ``pool="mean"`` (default) averages the grid*grid tokens -> (..., d_model);
    ``pool="flatten"`` concatenates them -> (..., grid*grid*d_model).
    """

    def __init__(
        self,
        in_channels: int,
        map_size: tuple[int, int] = (222, 222),
        grid: int = 3,
        d_model: int = 512,
        n_layers: int = 4,
        n_heads: int = 8,
        dropout: float = 0.0,
        pool: str = "mean",
        dim_feedforward: int | None = None,
    ):
        super().__init__()
        if pool not in ("mean", "flatten"):
            raise ValueError(f"pool must be 'mean' or 'flatten', got {pool!r}")
        h, w = map_size
        self.in_channels, self.map_size, self.grid, self.pool = in_channels, (h, w), grid, pool
        self.ph, self.pw = -(-h // grid), -(-w // grid)
        self.pad_h, self.pad_w = self.ph * grid - h, self.pw * grid - w
        self.n_tokens = grid * grid
        self.embed = nn.Linear(in_channels * self.ph * self.pw, d_model)
        self.register_buffer("pos", sinusoidal_embedding(self.n_tokens, d_model), persistent=False)
        layer = nn.TransformerEncoderLayer(
            d_model,
            n_heads,
            dim_feedforward=dim_feedforward or 4 * d_model,
            dropout=dropout,
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(
            layer, n_layers, norm=nn.LayerNorm(d_model), enable_nested_tensor=False
        )
        self.out_dim = d_model if pool == "mean" else self.n_tokens * d_model

    def patches(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, grid*grid, C*ph*pw), patches in row-major order."""
        if self.pad_h or self.pad_w:
            x = F.pad(x, (0, self.pad_w, 0, self.pad_h))
        b, c = x.shape[:2]
        g = self.grid
        x = x.reshape(b, c, g, self.ph, g, self.pw).permute(0, 2, 4, 1, 3, 5)
        return x.reshape(b, g * g, c * self.ph * self.pw)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x, lead = flatten_lead(x, 3)
        if tuple(x.shape[-2:]) != self.map_size or x.shape[-3] != self.in_channels:
            raise ValueError(f"expected (..., {self.in_channels}, {self.map_size}), got {tuple(x.shape)}")
        tokens = self.encoder(self.embed(self.patches(x)) + self.pos)
        out = tokens.mean(1) if self.pool == "mean" else tokens.flatten(1)
        return out.reshape(*lead, self.out_dim)
