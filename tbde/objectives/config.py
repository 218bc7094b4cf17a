"""The algorithm's schema (``algo=maddpg``): the MADDPG loss, its targets and its optimisers.

Table 1 of the paper: Adam, lr 1e-3. What the trainer does with the algorithm (batch, replay,
updates per batch, warm-up, budget) is `tbde.training.config.TrainerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tbde.world.config import need, one_of

DISCOUNTS = ("step", "time")
LOSS_FUNCTIONS = ("l2", "smooth_l1")
VALUE_ESTIMATORS = ("td0", "td_lambda")


@dataclass
class MADDPGConfig:
    name: str = "maddpg"
    lr_actor: float = 1.0e-3
    lr_critic: float = 1.0e-3
    gamma: float = 0.95
    value_estimator: str = "td0"  # td0: TorchRL TD0Estimator | td_lambda: TDLambdaEstimator over the slice
    lmbda: float = 0.9  # td_lambda only
    discount: str = "step"  # step: gamma per decision | time: gamma ** elapsed seconds (semi-MDP)
    tau: float = 0.01  # SoftUpdate: target <- (1 - tau) target + tau online, after every update
    gumbel_tau: float = 1.0  # straight-through Gumbel-softmax temperature
    logit_reg: float = 1.0e-3
    loss_function: str = "l2"  # l2 | smooth_l1
    grad_clip: float | None = 10.0  # max gradient norm (None: none)
    # rewards x this in the TD target (the paper's reward is ~ -50 per step: Q ~ -10 instead of -1000)
    reward_scale: float = 0.01

    def __post_init__(self):
        one_of("algo.name", self.name, ("maddpg",))
        for key in ("lr_actor", "lr_critic", "reward_scale"):
            value = getattr(self, key)
            need(value > 0 and math.isfinite(value), f"algo.{key}", "a finite number > 0", value)
        need(0.0 <= self.gamma <= 1.0, "algo.gamma", "in [0, 1]", self.gamma)
        need(0.0 <= self.lmbda <= 1.0, "algo.lmbda", "in [0, 1]", self.lmbda)
        need(0.0 < self.tau <= 1.0, "algo.tau", "in (0, 1]", self.tau)
        need(self.gumbel_tau > 0, "algo.gumbel_tau", "> 0", self.gumbel_tau)
        need(self.logit_reg >= 0, "algo.logit_reg", ">= 0", self.logit_reg)
        need(self.grad_clip is None or self.grad_clip > 0, "algo.grad_clip", "> 0 or null", self.grad_clip)
        one_of("algo.value_estimator", self.value_estimator, VALUE_ESTIMATORS)
        one_of("algo.discount", self.discount, DISCOUNTS)
        one_of("algo.loss_function", self.loss_function, LOSS_FUNCTIONS)
