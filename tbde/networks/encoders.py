"""Map encoders by name: both take (..., C, H, W) float maps and return (..., out_dim) features."""

from __future__ import annotations

from torch import nn

from tbde.networks.cnn import CNNEncoder
from tbde.networks.mfe import TransformerMFE

ENCODERS = {"transformer": TransformerMFE, "cnn": CNNEncoder}


def make_encoder(kind: str, in_channels: int, map_size=(222, 222), **kwargs) -> nn.Module:
    """``kind`` in ``ENCODERS`` ("transformer": TBDE-Net's MFE, "cnn": baseline)."""
    try:
        cls = ENCODERS[kind]
    except KeyError:
        raise ValueError(f"unknown encoder {kind!r}; choose from {sorted(ENCODERS)}") from None
    return cls(in_channels, map_size=tuple(map_size), **kwargs)
