"""The paper's map action head (paper 4.2, Figure 3): embedding -> logits over every cell."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.weak import WeakIdKeyDictionary

from tbde.networks.agents import AgentStack
from tbde.networks.channels import PolicyChannels

#: weight -> transposed copy, for ``MapHead._linear_t``; outside the module, so nothing is saved or
#: pickled with it, and gone with the weight.
_TRANSPOSED = WeakIdKeyDictionary()


class MapHead(nn.Module):
    """(..., in_dim) -> logits (..., H*W): Linear to 5x64x64, deconvs, 1-channel conv, bilinear.

    Default: ConvTranspose2d(5, 32, 4, 2) -> 130^2, ConvTranspose2d(32, 16, 4, 2) -> 262^2,
    Conv2d(16, 1, 3, 1) -> 260^2, bilinear -> (H, W); ReLU between layers, none on the logits.

    ``skip_channels > 0`` (not in the paper; a U-Net-style skip): the deconvolved features are
    resized to (H, W) first and the last convolution (same padding) sees them next to the policy's
    input layers ``forward(x, layers)`` (..., skip_channels, H, W), so a cell's logit can depend
    on what lies at that cell (e.g. its path length) without a map-sized linear decoder. The
    weights on the input layers start at zero (the untrained head is the deconvolution's alone).

    ``channels_last`` (set only by ``tbde.networks.inference.fast_inference``): the convolutions
    run on channels-last activations, the layout oneDNN's CPU kernels want (no reorder per call).
    """

    channels_last: bool = False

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

    def _linear_t(self, x: torch.Tensor) -> torch.Tensor:
        """``self.linear(x)`` from a transposed copy of the weight, kept until the weight changes:
        for a single row, (1, K) @ (K, N) streams the weight faster than F.linear's layout."""
        w = self.linear.weight
        key = (w.data_ptr(), w._version)  # an optimiser step or a load bumps the version
        hit = _TRANSPOSED.get(w)
        if hit is None or hit[0] != key:
            hit = _TRANSPOSED[w] = (key, w.detach().t().contiguous())
        return torch.addmm(self.linear.bias, x, hit[1])

    def forward(self, x: torch.Tensor, layers: torch.Tensor | None = None) -> torch.Tensor:
        lead = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        if self.channels_last:
            y = self._linear_t(x) if type(self.linear) is nn.Linear else self.linear(x)  # int8: as is
            y = _channels_last(self.net, y.reshape(-1, *self.seed_shape))
        else:
            y = self.net(self.linear(x).reshape(-1, *self.seed_shape))
        y = F.interpolate(y, size=self.map_size, mode="bilinear", align_corners=False)
        if self.skip_channels:
            if layers is None:
                raise ValueError("this MapHead has a skip connection: pass the input layers")
            y = self.out(torch.cat([y, layers.reshape(-1, *layers.shape[-3:])], dim=-3))
        return y.reshape(*lead, self.map_size[0] * self.map_size[1])


def _channels_last(net: nn.Sequential, y: torch.Tensor) -> torch.Tensor:
    """``net(y)`` with activations and (copied) conv weights channels-last: the same sums, with no
    per-call reorder of the activations inside oneDNN."""
    cl = torch.channels_last
    y = y.contiguous(memory_format=cl)
    for m in net:
        if isinstance(m, nn.ConvTranspose2d):
            y = F.conv_transpose2d(y, m.weight.contiguous(memory_format=cl), m.bias, m.stride, m.padding,
                                   m.output_padding, m.groups, m.dilation)
        elif isinstance(m, nn.Conv2d):
            y = m._conv_forward(y, m.weight.contiguous(memory_format=cl), m.bias)
        elif type(m) is nn.ReLU:
            y = y.relu_()  # y is this function's own temporary
        else:
            y = m(y)
    return y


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
