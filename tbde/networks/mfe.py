"""TBDE-Net's map feature extractor: a Transformer over map patches (paper 4.2, Figure 3).

Both take (..., C, H, W) float maps and return (..., out_dim) features; ``out_dim`` is an
attribute so heads can be sized from it.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from tbde.networks.layers import flatten_lead


def sinusoidal_embedding(n_positions: int, d_model: int) -> torch.Tensor:
    """Fixed (n_positions, d_model) sinusoidal position embedding (Vaswani et al.); odd d ok."""
    pos = torch.arange(n_positions, dtype=torch.float32).unsqueeze(1)
    div = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(10000.0) / d_model))
    pe = torch.zeros(n_positions, d_model)
    pe[:, 0::2] = torch.sin(pos * div)
    pe[:, 1::2] = torch.cos(pos * div[: d_model // 2])
    return pe


def cell_token(rows: torch.Tensor, cols: torch.Tensor, size: tuple[int, int], built: tuple[int, int],
               grid: int) -> torch.Tensor:
    """The patch token (row-major) that cell (rows, cols) of a ``size`` map falls in, for an MFE built
    for ``built`` maps (another size is resampled to it, ``TransformerMFE(resample=True)``)."""
    (h, w), (hb, wb) = size, built
    ph, pw = -(-hb // grid), -(-wb // grid)
    pr = torch.div(torch.div(rows * hb, h, rounding_mode="floor"), ph, rounding_mode="floor")
    pc = torch.div(torch.div(cols * wb, w, rounding_mode="floor"), pw, rounding_mode="floor")
    return pr.clamp(0, grid - 1) * grid + pc.clamp(0, grid - 1)


class TransformerMFE(nn.Module):
    """Grid-patch Transformer encoder.

    The map is zero-padded at the bottom/right to a multiple of ``grid`` and cut into
    ``grid x grid`` patches (74 x 74 for 222 x 222 and grid 3), each flattened and mapped by one
    shared ``nn.Linear(C * ph * pw, d_model)``; fixed sinusoidal position embeddings (row-major
    patch order) are added; then ``n_layers`` ``nn.TransformerEncoderLayer`` (batch_first,
    **pre-norm**: LayerNorm before attention / feed-forward, ReLU, ff width 4 * d_model) and a
    final LayerNorm. ``pool="mean"`` (default) averages the grid*grid tokens -> (..., d_model);
    ``pool="flatten"`` concatenates them -> (..., grid*grid*d_model); ``pool="none"`` returns the
    un-pooled token grid (..., grid*grid, d_model) (TBDE-Net's pointer head reads the token at a cell).

    ``resample`` (the pointer head's MFE only): a map of another size than ``map_size`` is first
    resampled to it (adaptive average pooling), so each patch is the same share of any map and one
    patch layer runs every map size; ``token_index`` says which token a cell falls in. Off, another
    size is refused (the pixel head is sized by the map anyway).

    ``sparse_embed`` (set only by ``tbde.networks.inference.fast_inference``): the patch layer
    multiplies the dense channels as one block and adds the weight columns of the nonzero cells
    of the sparse ones (a cell or a few targets): the same sums, reading 2-3 of 7 channels' weights.
    """

    sparse_embed: bool = False
    #: A channel whose nonzero entries are at most this share of its cells is gathered.
    sparse_share = 0.01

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
        resample: bool = False,
    ):
        super().__init__()
        if pool not in ("mean", "flatten", "none"):
            raise ValueError(f"pool must be 'mean', 'flatten' or 'none', got {pool!r}")
        self.resample = bool(resample)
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
        self.out_dim = self.n_tokens * d_model if pool == "flatten" else d_model

    def patches(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, grid*grid, C*ph*pw), patches in row-major order."""
        if self.pad_h or self.pad_w:
            x = F.pad(x, (0, self.pad_w, 0, self.pad_h))
        b, c = x.shape[:2]
        g = self.grid
        x = x.reshape(b, c, g, self.ph, g, self.pw).permute(0, 2, 4, 1, 3, 5)
        return x.reshape(b, g * g, c * self.ph * self.pw)

    def token_index(self, rows: torch.Tensor, cols: torch.Tensor, h: int, w: int) -> torch.Tensor:
        """The token (row-major patch index) that cell (rows, cols) of an h x w map falls in."""
        return cell_token(rows, cols, (h, w), self.map_size, self.grid)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x, lead = flatten_lead(x, 3)
        if self.resample and tuple(x.shape[-2:]) != self.map_size:
            x = F.adaptive_avg_pool2d(x, self.map_size)
        if tuple(x.shape[-2:]) != self.map_size or x.shape[-3] != self.in_channels:
            raise ValueError(f"expected (..., {self.in_channels}, {self.map_size}), got {tuple(x.shape)}")
        p = self.patches(x)
        tokens = self.encoder((self._embed_sparse(p) if self.sparse_embed else self.embed(p)) + self.pos)
        if self.pool == "none":
            return tokens.reshape(*lead, self.n_tokens, self.out_dim)
        out = tokens.mean(1) if self.pool == "mean" else tokens.flatten(1)
        return out.reshape(*lead, self.out_dim)

    def _embed_sparse(self, p: torch.Tensor) -> torch.Tensor:
        """``self.embed(p)`` for p (B, T, C*ph*pw): runs of dense channels by matmul on column blocks
        of the weight (views, no copy), sparse channels by the weight columns of their nonzero cells."""
        b, t, k = p.shape
        x = p.reshape(b * t, k)
        w, area = self.embed.weight, self.ph * self.pw
        nonzero = x.reshape(b * t, self.in_channels, area) != 0
        dense = (nonzero.sum((0, 2)) > self.sparse_share * b * t * area).tolist()
        out = self.embed.bias.expand(b * t, -1).clone()
        start = None
        for c, is_dense in enumerate(dense + [False]):
            if is_dense and start is None:
                start = c
            elif not is_dense and start is not None:
                cols = slice(start * area, c * area)
                out.addmm_(x[:, cols], w[:, cols].t())
                start = None
        sparse = [c for c, is_dense in enumerate(dense) if not is_dense]
        if sparse:
            rows, ch, cell = nonzero[:, sparse].nonzero(as_tuple=True)
            cols = torch.tensor(sparse, device=x.device)[ch] * area + cell
            out.index_add_(0, rows, w.t()[cols] * x[rows, cols].unsqueeze(-1))
        return out.reshape(b, t, -1)
