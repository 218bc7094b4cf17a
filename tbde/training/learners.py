"""What an objective does with the collected data: MADDPG (off-policy slices) or PPO (on-policy).

A learner owns the loss module, its two optimisers (actor, critic), its buffer and its update
rule; the trainer calls ``extend(batch)`` after each collector batch, ``ready()``, then
``update_round()``, and logs what it returns (``loss_actor``, ``loss_value``, ``q_mean``: the
critic's mean estimate, Q for MADDPG and V for PPO).

- `MADDPGLearner`: the compact trajectory replay (`tbde.training.replay`), ``updates_per_batch``
  updates on ``(B, T)`` slices, each followed by TorchRL's ``SoftUpdate`` of the targets.
- `PPOLearner`: the batch just collected (GAE advantages from the value critic, `prepare_batch`)
  in an on-policy buffer, ``algo.epochs`` passes of ``algo.minibatch_size`` transitions sampled
  without replacement, then it is dropped.
"""

from __future__ import annotations

import warnings

import torch
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate

from tbde.envs.keys import STATE_VALUE
from tbde.modules.factory import action_mask_key, build_value
from tbde.objectives import MADDPGConfig, MADDPGLoss, PPOConfig
from tbde.objectives.ppo import make_ppo_loss, prepare_batch
from tbde.training.config import TrainConfig
from tbde.training.replay import make_replay_buffer, mark_segments


class TrainingError(RuntimeError):
    """The run cannot go on (a non-finite loss)."""


class _Learner:
    keeps_replay = False
    loss: torch.nn.Module
    actor_params: object
    critic_params: object

    def __init__(self, cfg: TrainConfig, device):
        self.cfg, self.device = cfg, device
        self.updates = 0  # the trainer's count, kept in step by it (actor warm-up)

    def _optimisers(self) -> None:
        a = self.cfg.algo
        self.opt_actor = torch.optim.Adam(list(self.actor_params.values(True, True)), lr=a.lr_actor)
        self.opt_critic = torch.optim.Adam(list(self.critic_params.values(True, True)), lr=a.lr_critic)

    def _step(self, loss_actor: torch.Tensor, loss_value: torch.Tensor) -> None:
        """Both backward passes before either step (the actor's graph may hold the critic's weights)."""
        for name, value in (("loss_actor", loss_actor), ("loss_value", loss_value)):
            if not torch.isfinite(value):
                raise TrainingError(f"{name} is {value.item()} at update {self.updates + 1}; stopped")
        self.opt_critic.zero_grad(set_to_none=True)
        self.opt_actor.zero_grad(set_to_none=True)
        (loss_value + loss_actor).backward()
        clip = self.cfg.algo.grad_clip
        if clip is not None:
            torch.nn.utils.clip_grad_norm_(list(self.critic_params.values(True, True)), clip)
            torch.nn.utils.clip_grad_norm_(list(self.actor_params.values(True, True)), clip)
        self.opt_critic.step()
        if self.updates >= self.cfg.trainer.actor_warmup_updates:  # the critic learns first
            self.opt_actor.step()
        self.updates += 1

    def after_warm_start(self) -> None:
        pass


class MADDPGLearner(_Learner):
    keeps_replay = True  # its replay outlives a batch: checkpoints store it (PPO's is refilled each batch)

    def __init__(self, cfg: TrainConfig, actor, critic, map_shape, device):
        super().__init__(cfg, device)
        self.loss = MADDPGLoss(actor, critic, cfg.algo)
        self.loss.set_keys(action_mask=action_mask_key(cfg.model))
        self.updater = SoftUpdate(self.loss, tau=cfg.algo.tau)
        # loss_actor reaches only the actor (critic params detached), loss_value only the critic
        self.actor_params, self.critic_params = self.loss.actor_network_params, self.loss.value_network_params
        self._optimisers()
        t = cfg.trainer
        self.replay = make_replay_buffer(t.buffer_size, t.batch_size, t.slice_len, map_shape,
                                         seed=cfg.seed + 1, sampling=t.slice_sampling)

    def extend(self, batch) -> None:
        self.replay.extend(mark_segments(batch))

    def ready(self) -> bool:
        t = self.cfg.trainer
        return len(self.replay) >= max(t.warmup_transitions, t.batch_size)

    def update_round(self) -> dict:
        out = {}
        for _ in range(self.cfg.trainer.updates_per_batch):
            out = self.loss(self.replay.sample().to(self.device))
            self._step(out["loss_actor"], out["loss_value"])
            self.updater.step()
        return {k: float(v.detach()) for k, v in out.items()}

    def after_warm_start(self) -> None:
        with warnings.catch_warnings():  # SoftUpdate copied the targets at construction: copy them again
            warnings.filterwarnings("ignore", "Updated already initialized")
            self.updater.init_()


class PPOLearner(_Learner):
    def __init__(self, cfg: TrainConfig, actor, map_shape, device):
        super().__init__(cfg, device)
        self.value = build_value(cfg.model).to(device)  # refuses the pixel head
        if cfg.model.memory != "none":
            raise ValueError("algo=ppo samples single transitions: it needs model.memory=none")
        self.loss = make_ppo_loss(actor, self.value, cfg.algo)
        self.actor_params = self.loss.actor_network_params
        self.critic_params = self.loss.critic_network_params
        self._optimisers()
        a = cfg.algo
        self.replay = TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.collector.frames_per_batch),
                                             sampler=SamplerWithoutReplacement(), batch_size=a.minibatch_size)

    def extend(self, batch) -> None:
        batch = prepare_batch(self.loss, batch.to(self.device), self.cfg.algo.reward_scale)
        self.replay.empty()
        self.replay.extend(batch.reshape(-1))

    def ready(self) -> bool:
        return len(self.replay) > 0

    def update_round(self) -> dict:
        a = self.cfg.algo
        rounds = max(1, len(self.replay) // a.minibatch_size)
        sums: dict[str, float] = {}
        for _ in range(a.epochs):
            for _ in range(rounds):
                mb = self.replay.sample()
                out = self.loss(mb)
                loss_actor = out["loss_objective"] + out.get("loss_entropy", 0.0)
                self._step(loss_actor, out["loss_critic"])
                for k, v in (("loss_actor", loss_actor), ("loss_value", out["loss_critic"]),
                             ("q_mean", mb.get(STATE_VALUE).mean()), ("kl_approx", out["kl_approx"]),
                             ("clip_fraction", out["clip_fraction"]), ("entropy", out["entropy"])):
                    sums[k] = sums.get(k, 0.0) + float(v.detach()) / (a.epochs * rounds)
        return sums


def make_learner(cfg: TrainConfig, actor, critic, map_shape, device) -> _Learner:
    if not isinstance(cfg.algo, (MADDPGConfig, PPOConfig)):
        raise ValueError(f"algo must be a MADDPGConfig or a PPOConfig (algo=maddpg | algo=ppo), got "
                         f"{type(cfg.algo).__name__}")
    if cfg.algo.name == "ppo":
        return PPOLearner(cfg, actor, map_shape, device)
    return MADDPGLearner(cfg, actor, critic, map_shape, device)
