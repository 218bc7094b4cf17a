"""Losses: the MADDPG LossModule for TBDE-Net's discrete cell actions."""

from tbde.objectives.maddpg import MADDPGLoss, gumbel_softmax_st

__all__ = ["MADDPGLoss", "gumbel_softmax_st"]
