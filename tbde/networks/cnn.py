"""A CNN map encoder (the DME-DRL-style baseline encoder), interchangeable with the Transformer MFE."""

from __future__ import annotations

import torch
from torch import nn

from tbde.networks.layers import flatten_lead


class CNNEncoder(nn.Module):
    """Small conv stack (DME-DRL-style baseline) with TransformerMFE's call signature.

    ``len(channels)`` stride-2 3x3 convs (the first 5x5) with ReLU, adaptive average pooling to
    ``pooled x pooled`` and a Linear to ``d_model`` (+ ReLU). Works for any map size >= 1.
    """

    def __init__(
        self,
        in_channels: int,
        map_size: tuple[int, int] = (222, 222),
        d_model: int = 512,
        channels: tuple[int, ...] = (32, 64, 64, 64),
        pooled: int = 4,
        downsample: int = 1,
        **_: object,
    ):
        super().__init__()
        if downsample < 1:
            raise ValueError(f"downsample must be >= 1, got {downsample}")
        self.in_channels, self.map_size = in_channels, tuple(map_size)
        layers: list[nn.Module] = [nn.AvgPool2d(downsample, ceil_mode=True)] if downsample > 1 else []
        c_in = in_channels
        for i, c in enumerate(channels):
            k = 5 if i == 0 else 3
            layers += [nn.Conv2d(c_in, c, k, stride=2, padding=k // 2), nn.ReLU()]
            c_in = c
        layers += [nn.AdaptiveAvgPool2d(pooled), nn.Flatten(), nn.Linear(c_in * pooled * pooled, d_model)]
        layers.append(nn.ReLU())
        self.net = nn.Sequential(*layers)
        self.out_dim = d_model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x, lead = flatten_lead(x, 3)
        return self.net(x).reshape(*lead, self.out_dim)
