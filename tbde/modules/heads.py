"""The paper's map action head (paper 4.2, Figure 3): embedding -> logits over every cell."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from tbde.modules.agents import AgentStack
from tbde.modules.channels import PolicyChannels


class MapHead(nn.Module):
    """(..., in_dim) -> logits (..., H*W): Linear to 5x64x64, deconvs, 1-channel conv, bilinear.

    Default: ConvTranspose2d(5, 32, 4, 2) -> 130^2, ConvTranspose2d(32, 16, 4, 2) -> 262^2,
    Conv2d(16, 1, 3, 1) -> 260^2, bilinear -> (H, W); ReLU between layers, none on the logits.

    ``skip_channels > 0`` (not in the paper; a U-Net-style skip): the deconvolved features are
    resized to (H, W) first and the last convolution (same padding) sees them next to the policy's
    input layers ``forward(x, layers)`` (..., skip_channels, H, W), so a cell's logit can depend
    on what lies at that cell (e.g. its path length) without a map-sized linear decoder. The
    weights on the input layers start at zero (the untrained head is the deconvolution's alone).
    """

    def __init__(
        self,
        in_dim: int,
        map_size=(222, 222),
        seed_shape=(5, 64, 64),
        deconv_channels=(32, 16),
        deconv_kernel: int = 4,
        deconv_stride: int = 2,
        conv_kernel: int = 3,
        skip_channels: int = 0,
    ):
        super().__init__()
        self.map_size = tuple(map_size)
        self.seed_shape = tuple(seed_shape)
        self.skip_channels = int(skip_channels)
        c = seed_shape[0]
        self.linear = nn.Linear(in_dim, c * seed_shape[1] * seed_shape[2])
        layers: list[nn.Module] = [nn.ReLU()]
        for co in deconv_channels:
            layers += [nn.ConvTranspose2d(c, co, deconv_kernel, deconv_stride), nn.ReLU()]
            c = co
        if self.skip_channels:
            self.net = nn.Sequential(*layers)
            self.out = nn.Conv2d(c + self.skip_channels, 1, conv_kernel, 1, padding=conv_kernel // 2)
            with torch.no_grad():
                self.out.weight[:, c:] = 0.0
        else:
            layers.append(nn.Conv2d(c, 1, conv_kernel, 1))
            self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor, layers: torch.Tensor | None = None) -> torch.Tensor:
        lead = x.shape[:-1]
        y = self.linear(x.reshape(-1, x.shape[-1])).reshape(-1, *self.seed_shape)
        y = self.net(y)
        y = F.interpolate(y, size=self.map_size, mode="bilinear", align_corners=False)
        if self.skip_channels:
            if layers is None:
                raise ValueError("this MapHead has a skip connection: pass the input layers")
            y = self.out(torch.cat([y, layers.reshape(-1, *layers.shape[-3:])], dim=-3))
        return y.reshape(*lead, self.map_size[0] * self.map_size[1])


class SkipHead(nn.Module):
    """``AgentStack`` of skip ``MapHead``s fed with the policy's input layers, rebuilt from the
    observation (the channels have no parameters; storing them would cost 8 x H x W floats).

    Its ``PolicyChannels`` give the path-length layer as ``distance_scale`` x the length in cells,
    not scaled by the map side as for the encoder: Adam moves a weight by about the learning rate
    per update, so after a few hundred updates (|w| ~ 0.05) targets 10 cells apart must already
    differ by a unit of logit or more.
    """

    def __init__(self, channels: PolicyChannels, heads: AgentStack):
        super().__init__()
        self.channels, self.heads = channels, heads

    def forward(self, x, *obs):
        return self.heads(x, self.channels(*obs))
