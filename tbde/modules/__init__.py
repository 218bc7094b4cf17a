"""TBDE-Net as TensorDictModules: input channels, map encoders, memory, heads, policy and critic."""

from tbde.modules.channels import CRITIC_LAYERS, POLICY_LAYERS, CriticChannels, PolicyChannels
from tbde.modules.cnn import CNNEncoder
from tbde.modules.critic import TBDECritic, make_critic
from tbde.modules.encoders import make_encoder
from tbde.modules.heads import MapHead, SkipHead
from tbde.modules.memory import AgentLSTM, find_lstm, primer
from tbde.modules.mfe import TransformerMFE, sinusoidal_embedding
from tbde.modules.policy import PolicyTrunk, TBDEPolicyNet, make_policy, uses_distances

__all__ = [
    "AgentLSTM",
    "CNNEncoder",
    "CRITIC_LAYERS",
    "CriticChannels",
    "MapHead",
    "POLICY_LAYERS",
    "PolicyChannels",
    "PolicyTrunk",
    "SkipHead",
    "TBDECritic",
    "TBDEPolicyNet",
    "TransformerMFE",
    "find_lstm",
    "make_critic",
    "make_encoder",
    "make_policy",
    "primer",
    "sinusoidal_embedding",
    "uses_distances",
]
