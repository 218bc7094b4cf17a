"""The algorithm's schemas (``algo=maddpg`` | ``algo=ppo``): the loss, its targets and its optimisers.

`AlgoConfig` holds what every objective has (the name, the learning rates, gamma, the gradient
clip, the reward scale); `MADDPGConfig` (Table 1 of the paper: Adam, lr 1e-3) and `PPOConfig`
(TorchRL's ``ClipPPOLoss`` with GAE) extend it, so Hydra swaps one for the other and refuses a key
the chosen one does not have. What the trainer does with the algorithm (batch, replay, updates
per batch, warm-up, budget) is `tbde.training.config.TrainerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tbde.config import need, one_of

DISCOUNTS = ("step", "time")
LOSS_FUNCTIONS = ("l2", "smooth_l1")
VALUE_ESTIMATORS = ("td0", "td_lambda")


OBJECTIVES = ("maddpg", "ppo")


@dataclass
class AlgoConfig:
    """What every objective has; ``name`` picks the objective (`OBJECTIVES`)."""

    name: str = "maddpg"
    lr_actor: float = 1.0e-3
    lr_critic: float = 1.0e-3
    gamma: float = 0.95
    lmbda: float = 0.9
    grad_clip: float | None = 10.0  # max gradient norm (None: none)
    # rewards x this in the value targets (the paper's reward is ~ -50 per step: Q ~ -10, not -1000)
    reward_scale: float = 0.01

    def __post_init__(self):
        one_of("algo.name", self.name, OBJECTIVES)
        for key in ("lr_actor", "lr_critic", "reward_scale"):
            value = getattr(self, key)
            need(value > 0 and math.isfinite(value), f"algo.{key}", "a finite number > 0", value)
        need(0.0 <= self.gamma <= 1.0, "algo.gamma", "in [0, 1]", self.gamma)
        need(0.0 <= self.lmbda <= 1.0, "algo.lmbda", "in [0, 1]", self.lmbda)
        need(self.grad_clip is None or self.grad_clip > 0, "algo.grad_clip", "> 0 or null", self.grad_clip)


@dataclass
class MADDPGConfig(AlgoConfig):
    """MADDPG (`tbde.objectives.maddpg`); lmbda is used by value_estimator=td_lambda only."""

    name: str = "maddpg"
    value_estimator: str = "td0"  # td0: TorchRL TD0Estimator | td_lambda: TDLambdaEstimator over the slice
    # step: gamma per env step (with model.turns, per robot's turn) | time: gamma ** elapsed seconds
    discount: str = "step"
    tau: float = 0.01  # SoftUpdate: target <- (1 - tau) target + tau online, after every update
    gumbel_tau: float = 1.0  # straight-through Gumbel-softmax temperature
    logit_reg: float = 1.0e-3
    loss_function: str = "l2"  # l2 | smooth_l1

    def __post_init__(self):
        super().__post_init__()
        one_of("algo.name", self.name, ("maddpg",))
        need(0.0 < self.tau <= 1.0, "algo.tau", "in (0, 1]", self.tau)
        need(self.gumbel_tau > 0, "algo.gumbel_tau", "> 0", self.gumbel_tau)
        need(self.logit_reg >= 0, "algo.logit_reg", ">= 0", self.logit_reg)
        one_of("algo.value_estimator", self.value_estimator, VALUE_ESTIMATORS)
        one_of("algo.discount", self.discount, DISCOUNTS)
        one_of("algo.loss_function", self.loss_function, LOSS_FUNCTIONS)


@dataclass
class PPOConfig(AlgoConfig):
    """PPO (TorchRL's ``ClipPPOLoss``) with GAE advantages from a centralised value critic that may
    see privileged state (the server's map, every robot, the true coverage); actors never do.
    Each collected batch (``collector.frames_per_batch``) is used for ``epochs`` passes of
    ``minibatch_size`` transitions, then dropped: the trainer's replay settings (buffer_size,
    batch_size, slice_len, warmup_transitions, updates_per_batch) are MADDPG's and unused here;
    ``trainer.actor_warmup_updates`` counts minibatch updates. gamma is per env step; with
    decisions in turn a step is one robot's turn (the turns before the world runs have reward 0)."""

    name: str = "ppo"
    lr_actor: float = 1.0e-4
    lr_critic: float = 1.0e-3
    gamma: float = 1.0  # per env step; the time reward already counts seconds
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.003
    critic_coeff: float = 1.0
    epochs: int = 4
    minibatch_size: int = 64
    normalize_advantage: bool = True
    grad_clip: float | None = 1.0
    reward_scale: float = 0.1

    def __post_init__(self):
        super().__post_init__()
        one_of("algo.name", self.name, ("ppo",))
        need(0.0 < self.clip_epsilon < 1.0, "algo.clip_epsilon", "in (0, 1)", self.clip_epsilon)
        need(self.entropy_coeff >= 0, "algo.entropy_coeff", ">= 0", self.entropy_coeff)
        need(self.critic_coeff > 0, "algo.critic_coeff", "> 0", self.critic_coeff)
        need(self.epochs >= 1, "algo.epochs", ">= 1", self.epochs)
        need(self.minibatch_size >= 1, "algo.minibatch_size", ">= 1", self.minibatch_size)
