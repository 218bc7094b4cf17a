"""MADDPG for discrete cell actions (paper 4.3): per-robot actors and centralised critics.

TorchRL's ``DDPGLoss`` assumes continuous actions, so this is our own ``LossModule``:

- **Critic** (per robot i, its own parameters when the networks were built per agent):
  ``Q_i(s, a_1..a_n)`` regressed on the TD(0) target of TorchRL's ``TD0Estimator``,
  ``r + gamma * (1 - terminated) * Q'_i(s', a'_1..a'_n)``, where the target actors pick ``a'`` by
  their masked argmax (the greedy action used at test time) and ``Q'`` is the target critic.
- **Actor**: the discrete action is relaxed by the **straight-through Gumbel-softmax** (MADDPG's
  discrete variant, Lowe et al. 2017; Jang et al. 2017): the forward value is the one-hot of a
  Gumbel-max sample from the masked logits, so the critic sees a real cell as in the buffer, and
  the gradient is that of ``softmax((logits + g) / tau)``. Chosen over plain softmax (the
  critic would see a blurred action it was never trained on) and over REINFORCE (high variance
  over ~10^4 cells). Loss: ``-mean_i Q_i(s, a~_1..a~_n)`` with every acting robot's action taken
  from its current policy (the cooperative form, as in TorchRL's MADDPG example: the team shares
  one reward), plus ``logit_reg * mean(logit^2)`` over the frontier cells (MADDPG's regulariser).
- **Non-acting robots** (``("agents", "acting")`` False: they keep their goal and the env ignored
  their action) are left out of the joint action the critics see (their goal is in the state
  layers already), so no gradient reaches their policies, and out of the regulariser.
- Sequences: batches are ``(B, T)`` slices from a ``SliceSampler`` (``output_layout=
  "batch_time"``); LSTM actors run over them in recurrent mode from the stored recurrent state;
  padded steps (``("collector", "mask")`` False) are masked out of every term.
- **Time-outs**: a truncated step reaches a state where no robot acts (the world stopped them
  all); the critic never trains on one, so that step is left out of the value loss and no
  return bootstraps from it (TD(lambda) stops one step earlier, at the last state with actors).
- ``discount="time"`` discounts by ``gamma ** elapsed_s`` (a semi-MDP: decision steps last
  different times); ``"step"`` (default) by ``gamma`` per decision.

Targets are copies of the online parameters (``target_actor_network_params``,
``target_value_network_params``), updated by ``torchrl.objectives.SoftUpdate``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import InteractionType, TensorDictModule, TensorDictParams, set_interaction_type
from tensordict.utils import NestedKey
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import LossModule, ValueEstimators
from torchrl.objectives.value import TD0Estimator, TDLambdaEstimator

from tbde.envs import keys
from tbde.objectives.config import MADDPGConfig

# The estimator reads these from the small TensorDict ``_target`` builds (never from the batch).
_EST_REWARD, _EST_DONE, _EST_TERMINATED = ("est", "reward"), ("est", "done"), ("est", "terminated")
_EST_STEPS, _EST_VALUE = ("est", "steps_to_next_obs"), ("est", "value")


def gumbel_softmax_st(
    logits: torch.Tensor, mask: torch.Tensor, tau: float = 1.0, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Straight-through Gumbel-softmax over the True cells of ``mask`` (each row has one).

    Forward: the one-hot of ``argmax(logits + g)`` (a sample of the masked categorical);
    backward: the gradient of ``softmax((logits + g) / tau)``. Masked cells are exactly 0.
    """
    u = torch.rand(logits.shape, generator=generator, device=logits.device, dtype=logits.dtype)
    g = -torch.log(-torch.log(u.clamp_(1e-10, 1.0 - 1e-7)))
    z = ((logits + g) / tau).masked_fill(~mask, float("-inf"))
    soft = torch.softmax(z, dim=-1)
    hard = torch.zeros_like(soft).scatter_(-1, soft.argmax(-1, keepdim=True), 1.0)
    return hard + soft - soft.detach()


class MADDPGLoss(LossModule):
    """MADDPG loss over an actor (``make_policy``) and a critic (``make_critic``).

    ``forward(td)`` with ``td`` of batch (B, T) -> TensorDict of ``loss_actor``, ``loss_value``
    and detached diagnostics (``q_mean``, ``target_mean``, ``td_error``, ``logit_reg``).
    Optimise ``actor_network_params`` with ``loss_actor`` and ``value_network_params`` with
    ``loss_value`` (separate optimisers; the critic's gradient never reaches the actor).

    Args:
        actor: the policy (``tbde.networks.make_policy``), writing ("agents", "logits"/"action").
        critic: the centralised critic (``tbde.networks.make_critic``), writing
            ("agents", "state_action_value").
        config: a `MADDPGConfig` (default: Table 1's values); ``**overrides`` replace its fields
            (``gamma=0.9``) and are validated by it. ``loss.set_keys(reward=...)`` renames a key.

    Examples:
        A tiny TBDE-Net on a 40 x 40 map: a short rollout into the trajectory replay, (B, T) slices
        from it, the two losses and their gradients.

        >>> import torch
        >>> from torchrl.envs import InitTracker, TransformedEnv
        >>> from torchrl.objectives import SoftUpdate
        >>> from tbde.envs.torchrl_env import ExplorationEnv
        >>> from tbde.networks.config import CriticConfig, HeadConfig, TBDENetConfig
        >>> from tbde.networks.factory import build_actor_critic
        >>> from tbde.training.replay import make_replay_buffer, mark_segments
        >>> from tbde.world import WorldConfig, random_map
        >>> _ = torch.manual_seed(0)
        >>> model = TBDENetConfig(d_model=16, n_layers=1, n_heads=2, mlp_hidden=[16], memory="none",
        ...                       head=HeadConfig(seed_shape=[2, 8, 8], deconv_channels=[4]),
        ...                       critic=CriticConfig(mlp_hidden=[16], head_hidden=[8]))
        >>> actor, critic = build_actor_critic(model, (40, 40), n_agents=2)
        >>> world = WorldConfig(n_robots=2, sensor_range_m=1.5)
        >>> env = TransformedEnv(ExplorationEnv([random_map(0, size=40)], world, seed=0), InitTracker())
        >>> replay = make_replay_buffer(64, batch_size=8, slice_len=4, map_shape=(40, 40), seed=0)
        >>> _ = replay.extend(mark_segments(env.rollout(16, actor, break_when_any_done=False)))
        >>> batch = replay.sample()  # 2 slices of 4 steps
        >>> batch.batch_size
        torch.Size([2, 4])
        >>> loss = MADDPGLoss(actor, critic, gamma=0.9, value_estimator="td_lambda")
        >>> loss.tensor_keys.reward
        ('agents', 'reward')
        >>> targets = SoftUpdate(loss, tau=0.01)
        >>> losses = loss(batch)
        >>> sorted(losses.keys())
        ['logit_reg', 'loss_actor', 'loss_value', 'q_mean', 'target_mean', 'td_error']
        >>> (losses["loss_actor"] + losses["loss_value"]).backward()
        >>> [any(p.grad is not None for p in params.values(True, True))
        ...  for params in (loss.actor_network_params, loss.value_network_params)]
        [True, True]
        >>> torch.optim.Adam(loss.parameters(), lr=1e-3).step()
        >>> targets.step()  # the target networks follow
    """

    @dataclass
    class _AcceptedKeys:
        """The batch's keys (``loss.set_keys(name=key)`` to change one); defaults from `tbde.envs.keys`."""

        action: NestedKey = keys.ACTION
        action_mask: NestedKey = keys.ACTION_MASK
        logits: NestedKey = keys.LOGITS
        acting: NestedKey = keys.ACTING
        reward: NestedKey = keys.REWARD
        done: NestedKey = keys.DONE
        terminated: NestedKey = keys.TERMINATED
        truncated: NestedKey = keys.TRUNCATED
        elapsed_s: NestedKey = keys.ELAPSED_S
        state_action_value: NestedKey = keys.STATE_ACTION_VALUE
        is_init: NestedKey = keys.IS_INIT
        valid: NestedKey = keys.VALID
        slice_end: NestedKey = keys.SLICE_END

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    default_value_estimator = ValueEstimators.TD0
    actor_network: TensorDictModule
    value_network: TensorDictModule
    actor_network_params: TensorDictParams
    value_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(self, actor, critic, config: MADDPGConfig | None = None, **overrides):
        super().__init__()
        cfg = dataclasses.replace(config or MADDPGConfig(), **overrides)  # validated by MADDPGConfig
        self.config = cfg
        self.gamma, self.lmbda = float(cfg.gamma), float(cfg.lmbda)
        self.reward_scale = float(cfg.reward_scale)
        self.gumbel_tau, self.logit_reg = float(cfg.gumbel_tau), float(cfg.logit_reg)
        self.discount, self.loss_function = cfg.discount, cfg.loss_function
        self.convert_to_functional(actor, "actor_network", create_target_params=True)
        self.convert_to_functional(critic, "value_network", create_target_params=True)
        kind = ValueEstimators.TD0 if cfg.value_estimator == "td0" else ValueEstimators.TDLambda
        self.make_value_estimator(kind, gamma=self.gamma)

    def make_value_estimator(self, value_type: ValueEstimators = None, **hyperparams):
        value_type = value_type or ValueEstimators.TD0
        gamma = hyperparams.get("gamma", self.gamma)
        # value_network=None: the next values come from the target actor + critic (see _target).
        if value_type == ValueEstimators.TD0:
            est = TD0Estimator(gamma=gamma, value_network=None)
        elif value_type == ValueEstimators.TDLambda:
            est = TDLambdaEstimator(  # the loop form: the vectorised one rejects (B, T, n, 1) rewards
                gamma=gamma, lmbda=hyperparams.get("lmbda", self.lmbda), value_network=None, vectorized=False
            )
        else:
            raise NotImplementedError(f"MADDPGLoss supports TD0 and TDLambda targets, got {value_type}")
        est.set_keys(value=_EST_VALUE, reward=_EST_REWARD, done=_EST_DONE, terminated=_EST_TERMINATED,
                     steps_to_next_obs=_EST_STEPS)
        self._value_estimator = est
        self.value_type = value_type
        return self

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass  # the estimator reads the private TensorDict of ``_target``, whatever the batch's keys

    # ----------------------------------------------------------------- parts
    def _critic(self, td: TensorDictBase, actions: torch.Tensor, params) -> torch.Tensor:
        action_key = self.tensor_keys.action
        sub = td.select(*[k for k in self.value_network.in_keys if k != action_key], strict=True)
        sub.set(action_key, actions)
        with params.to_module(self.value_network):
            return self.value_network(sub).get(self.tensor_keys.state_action_value)

    def _actor_logits(self, td: TensorDictBase, params, greedy: bool = False) -> TensorDictBase:
        """The actor over (B, T) in recurrent mode; ``greedy``: masked argmax actions (no sampling)."""
        sub = td.select(*self.actor_network.in_keys, strict=False)
        kind = InteractionType.DETERMINISTIC if greedy else InteractionType.RANDOM
        with params.to_module(self.actor_network), set_recurrent_mode(True), set_interaction_type(kind):
            return self.actor_network(sub)

    def _target(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """TD target (B, T, n, 1) from the target actor and critic on the next observations, and
        where it is usable (B, T).

        A step into a time-out (truncated: the world stops every robot) reaches a state where no
        robot acts: the critic never trains on such a state (every stored step has an actor), so
        its value there is noise. Such a step is unusable (left out of the value loss), and a
        return stops one step before it, at the last state that has actors (TD(lambda)).

        Reads ``td`` only: the estimator gets its own TensorDict of per-agent reward, done,
        terminated and (``discount="time"``) elapsed seconds."""
        k = self.tensor_keys
        nxt = td.get("next").select(*self.actor_network.in_keys, *self.value_network.in_keys, k.acting,
                                    strict=False)
        nxt.set(k.is_init, td.get(k.is_init))  # each slice's next-sequence starts from its stored state
        with torch.no_grad():
            out = self._actor_logits(nxt, self.target_actor_network_params, greedy=True)
            a_next = torch.where(nxt.get(k.acting).squeeze(-1), out.get(k.action), -1)
            next_q = self._critic(nxt, a_next, self.target_value_network_params)
            done = td.get(("next", k.done))
            terminated = td.get(("next", k.terminated))
            n = next_q.shape[-2]
            expand = (*done.shape[:-1], n, 1)
            # done: where a return stops (episode ends, and slice ends: the SliceSampler marks them
            # truncated); terminated: where bootstrapping stops.
            done = done | td.get(("next", k.truncated), torch.zeros_like(done))
            slice_end = td.get(k.slice_end, None)  # the SliceSampler's batch_time layout marks it here
            if slice_end is not None:
                done = done | slice_end.reshape(done.shape)
            dead_end = ~nxt.get(k.acting).any(-2) & ~terminated  # (B, T, 1): no actor after it
            before = torch.zeros_like(dead_end)
            before[:, :-1] = dead_end[:, 1:]
            done = done | before
            reward = td.get(("next", k.reward))
            if self.reward_scale != 1.0:
                reward = reward * self.reward_scale
            est = {
                ("next", *_EST_REWARD): reward,
                ("next", *_EST_DONE): done.unsqueeze(-2).expand(expand),
                ("next", *_EST_TERMINATED): terminated.unsqueeze(-2).expand(expand),
            }
            if self.discount == "time":
                est[_EST_STEPS] = td.get(("next", k.elapsed_s)).unsqueeze(-2).expand(expand)
            est_td = TensorDict(est, batch_size=td.batch_size, device=td.device)
            next_q = next_q.masked_fill(dead_end.unsqueeze(-2), 0.0)  # never read: no NaN can leak
            return self.value_estimator.value_estimate(est_td, next_value=next_q), ~dead_end.squeeze(-1)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        td = tensordict
        k = self.tensor_keys
        if td.batch_dims != 2:
            raise ValueError(f"MADDPGLoss expects (B, T) slices, got batch size {tuple(td.batch_size)}")
        valid = td.get(k.valid, None)
        if valid is None:
            valid = torch.ones(td.batch_size, dtype=torch.bool, device=td.device)
        acting = td.get(k.acting)  # (B, T, n, 1)
        n = acting.shape[-2]
        w = valid.reshape(*valid.shape, 1, 1).expand(*valid.shape, n, 1).to(torch.float32)
        denom = w.sum().clamp_min(1.0)

        # Critic: Q_i(s, a) on the stored joint action (non-acting robots left out) vs the TD target.
        target, usable = self._target(td)
        w_value = w * usable.reshape(*usable.shape, 1, 1).to(w.dtype)
        denom_value = w_value.sum().clamp_min(1.0)
        a_taken = torch.where(acting.squeeze(-1), td.get(k.action), -1)
        q = self._critic(td, a_taken, self.value_network_params)
        err = q - target
        if self.loss_function == "l2":
            per = err.pow(2)
        else:
            per = torch.nn.functional.smooth_l1_loss(q, target, reduction="none")
        loss_value = (per * w_value).sum() / denom_value

        # Actor: straight-through Gumbel-softmax actions of the acting robots into the critics.
        out = self._actor_logits(td, self.actor_network_params, greedy=True)  # logits only: skip sampling
        logits, mask = out.get(k.logits), out.get(k.action_mask)  # the actor's mask (an input or its own)
        relaxed = gumbel_softmax_st(logits, mask, self.gumbel_tau) * acting.to(logits.dtype)
        q_pi = self._critic(td, relaxed, self.value_network_params.detach())
        loss_actor = -(q_pi * w).sum() / denom
        reg_w = (mask & acting & valid.reshape(*valid.shape, 1, 1)).to(logits.dtype)
        reg = (logits.pow(2) * reg_w).sum() / reg_w.sum().clamp_min(1.0)
        loss_actor = loss_actor + self.logit_reg * reg

        with torch.no_grad():
            info = {
                "q_mean": (q * w).sum() / denom,
                "target_mean": (target * w_value).sum() / denom_value,
                "td_error": ((err.abs()) * w_value).sum() / denom_value,
                "logit_reg": reg.detach(),
            }
        return TensorDict({"loss_actor": loss_actor, "loss_value": loss_value, **info}, batch_size=[])
