"""Losses: the MADDPG LossModule for TBDE-Net's discrete cell actions, PPO (TorchRL's ClipPPOLoss
with GAE) for the candidate policy, and their schemas."""

from tbde.objectives.config import AlgoConfig, MADDPGConfig, PPOConfig
from tbde.objectives.maddpg import MADDPGLoss, gumbel_softmax_st
from tbde.objectives.ppo import make_ppo_loss, prepare_batch

__all__ = ["AlgoConfig", "MADDPGConfig", "MADDPGLoss", "PPOConfig", "gumbel_softmax_st", "make_ppo_loss",
           "prepare_batch"]
