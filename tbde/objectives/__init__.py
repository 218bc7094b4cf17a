"""Losses: the MADDPG LossModule for TBDE-Net's discrete cell actions, and its schema."""

from tbde.objectives.config import MADDPGConfig
from tbde.objectives.maddpg import MADDPGLoss, gumbel_softmax_st

__all__ = ["MADDPGConfig", "MADDPGLoss", "gumbel_softmax_st"]
