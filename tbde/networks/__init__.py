"""TBDE-Net as TensorDictModules: input channels, map encoders, memory, heads, policy and critic."""

from tbde.networks.channels import CRITIC_LAYERS, POLICY_LAYERS, CriticChannels, PolicyChannels
from tbde.networks.cnn import CNNEncoder
from tbde.networks.critic import TBDECritic, make_critic
from tbde.networks.encoders import make_encoder
from tbde.networks.heads import MapHead, SkipHead
from tbde.networks.memory import AgentLSTM, find_lstm, primer
from tbde.networks.mfe import TransformerMFE, sinusoidal_embedding
from tbde.networks.policy import PolicyTrunk, TBDEPolicyNet, make_policy, uses_distances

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
