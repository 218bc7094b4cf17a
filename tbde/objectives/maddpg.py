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

**The per-candidate form** (``actor_loss="expected"``, chosen by ``"auto"`` when the critic is
`tbde.networks.candidate_q`'s, one Q per candidate target of each robot): the critic regresses
``Q_i(s, a_i)`` of the action taken (its candidate) on ``r + gamma * V'(s')``, where ``V'(s')`` is
the mean, over the robots that decide in ``s'``, of ``sum_j pi'_j Q'_j`` (the target actor's
probabilities, the target critic); the actor minimises ``-sum_j pi_j Q_j - entropy_coeff * H(pi)
(+ kl_coeff * KL(pi || the warm-start policy))``, the exact expectation over its candidates (as
TorchRL's ``DiscreteSACLoss`` and marmotlab's SAC explorers do for masked discrete actions): no
relaxation, no gradient taken around one sampled action. ``actor_loss="policy_input"`` is the paper's
form (section 4.3, Figure 4): the critic reads the actor's action probabilities as its action
input, ``Q(s, pi(.|s))``, with the gradient through ``pi``; ``"gumbel"`` is the straight-through form.
The team shares one reward: the per-candidate targets use the robots' mean reward.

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
from tbde.networks.agents import only_rows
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


def resolve_actor_loss(actor_loss: str, per_candidate: bool) -> str:
    """``algo.actor_loss`` for a critic that scores candidates (``per_candidate``) or reads the joint
    action; ``auto``: expected for the first, gumbel for the second. ValueError for a mismatch."""
    if actor_loss == "auto":
        return "expected" if per_candidate else "gumbel"
    if per_candidate and actor_loss != "expected":
        raise ValueError(f"algo.actor_loss={actor_loss} needs a critic of the joint action; the "
                         "per-candidate critic takes actor_loss=expected (or auto)")
    if not per_candidate and actor_loss == "expected":
        raise ValueError("algo.actor_loss=expected needs the per-candidate critic (a model with frontier "
                         "candidates: model=tbde_candidates, or model=tbde model.head_type=pointer)")
    return actor_loss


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
    #: the per-candidate form reads the deciding robots' policies alone: the actor's towers run on their rows
    #: only (`tbde.networks.agents.only_rows`; exact, n times less work with decisions in turn)
    deciding_rows_only = True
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
        self.actor_loss = resolve_actor_loss(cfg.actor_loss, keys.CANDIDATE_Q in critic.out_keys)
        self.entropy_coeff, self.kl_coeff = float(cfg.entropy_coeff), float(cfg.kl_coeff)
        self.reference_params = None  # the warm-start policy's weights (`set_reference`), for the KL term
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

    def set_reference(self) -> None:
        """Keep the actor's current weights (the warm start's) as the KL term's reference policy."""
        self.reference_params = self.actor_network_params.detach().clone()

    def _returns(self, td: TensorDictBase, next_value: torch.Tensor, reward: torch.Tensor,
                 dead_end: torch.Tensor) -> torch.Tensor:
        """The value estimator's targets (B, T, m, 1) from ``next_value`` (B, T, m, 1) and ``reward``.

        ``dead_end`` (B, T, 1): the next state has no robot that decides (a time-out stopped them all):
        the critic never trains on such a state (every stored step has an actor), so its value there
        is noise; the return stops one step before it, at the last state with actors (TD(lambda)).
        Reads ``td`` only: the estimator gets its own TensorDict of reward, done, terminated and
        (``discount="time"``) elapsed seconds."""
        k = self.tensor_keys
        done = td.get(("next", k.done))
        terminated = td.get(("next", k.terminated))
        expand = (*done.shape[:-1], next_value.shape[-2], 1)
        # done: where a return stops (episode ends, and slice ends: the SliceSampler marks them
        # truncated); terminated: where bootstrapping stops.
        done = done | td.get(("next", k.truncated), torch.zeros_like(done))
        slice_end = td.get(k.slice_end, None)  # the SliceSampler's batch_time layout marks it here
        if slice_end is not None:
            done = done | slice_end.reshape(done.shape)
        before = torch.zeros_like(dead_end)
        before[:, :-1] = dead_end[:, 1:]
        done = done | before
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
        next_value = next_value.masked_fill(dead_end.unsqueeze(-2), 0.0)  # never read: no NaN can leak
        return self.value_estimator.value_estimate(est_td, next_value=next_value)

    def _next(self, td: TensorDictBase) -> tuple[TensorDictBase, torch.Tensor]:
        """The next observations (each slice's next-sequence from its stored recurrent state) and
        where no robot decides in them (B, T, 1)."""
        k = self.tensor_keys
        nxt = td.get("next").select(*self.actor_network.in_keys, *self.value_network.in_keys, k.acting,
                                    strict=False)
        nxt.set(k.is_init, td.get(k.is_init))
        dead_end = ~nxt.get(k.acting).any(-2) & ~td.get(("next", k.terminated))
        return nxt, dead_end

    def _target(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint-action critic: TD target (B, T, n, 1) from the target actor's greedy actions and the
        target critic on the next observations, and where it is usable (B, T)."""
        k = self.tensor_keys
        nxt, dead_end = self._next(td)
        with torch.no_grad():
            out = self._actor_logits(nxt, self.target_actor_network_params, greedy=True)
            a_next = torch.where(nxt.get(k.acting).squeeze(-1), out.get(k.action), -1)
            next_q = self._critic(nxt, a_next, self.target_value_network_params)
            target = self._returns(td, next_q, td.get(("next", k.reward)), dead_end)
        return target, ~dead_end.squeeze(-1)

    # ----------------------------------------------------------------- the per-candidate form
    def _candidate_q(self, td: TensorDictBase, params) -> torch.Tensor:
        sub = td.select(*self.value_network.in_keys, strict=True)
        with params.to_module(self.value_network):
            return self.value_network(sub).get(keys.CANDIDATE_Q)

    def _candidate_policy(self, td: TensorDictBase, params) -> tuple[torch.Tensor, torch.Tensor]:
        """(log pi over each robot's candidates (B, T, n, k), 0 on padding (pi is 0 there: read it
        through ``mask``); whether the robot decides with at least one candidate (B, T, n))."""
        k = self.tensor_keys
        acting = td.get(k.acting).squeeze(-1)
        sub = td.select(*self.actor_network.in_keys, strict=False)
        with (params.to_module(self.actor_network), set_recurrent_mode(True),
              only_rows(self.actor_network, acting if self.deciding_rows_only else None)):
            out = self.actor_network.get_dist_params(sub)  # the logits alone: no distribution over H*W
        cells, mask = td.get(keys.CANDIDATE_CELLS), td.get(keys.CANDIDATE_MASK)
        logits = out.get(k.logits).gather(-1, cells.clamp(min=0))
        deciding = acting & mask.any(-1)
        logits = logits.masked_fill(~mask, float("-inf"))
        logp = torch.log_softmax(logits.masked_fill(~deciding.unsqueeze(-1), 0.0), -1)
        return logp.masked_fill(~mask, 0.0), deciding  # 0, not -inf, on padding: no NaN gradient

    def _expected_target(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """TD target (B, T, 1, 1) of the team: V'(s') the mean over the deciding robots of
        sum_j pi'_j Q'_j; and where it is usable (B, T)."""
        k = self.tensor_keys
        nxt, dead_end = self._next(td)
        with torch.no_grad():
            logp, deciding = self._candidate_policy(nxt, self.target_actor_network_params)
            q = self._candidate_q(nxt, self.target_value_network_params)
            p = logp.exp() * nxt.get(keys.CANDIDATE_MASK)
            v = (p * q).sum(-1) * deciding  # (B, T, n)
            v = v.sum(-1) / deciding.sum(-1).clamp_min(1)
            reward = td.get(("next", k.reward)).mean(-2, keepdim=True)  # one team reward
            target = self._returns(td, v.reshape(*v.shape, 1, 1), reward, dead_end)
        return target, ~dead_end.squeeze(-1)

    def _forward_expected(self, td: TensorDictBase, valid: torch.Tensor) -> TensorDict:
        k = self.tensor_keys
        cells, mask = td.get(keys.CANDIDATE_CELLS), td.get(keys.CANDIDATE_MASK)
        acting = td.get(k.acting).squeeze(-1)
        taken = (cells == td.get(k.action).unsqueeze(-1)) & mask  # (B, T, n, k)
        chose = taken.any(-1) & acting & valid.unsqueeze(-1)  # robots whose action is a candidate

        # Critic: Q of the candidate each deciding robot took, against the team's TD target.
        target, usable = self._expected_target(td)
        q_all = self._candidate_q(td, self.value_network_params)
        q = q_all.gather(-1, taken.float().argmax(-1, keepdim=True)).squeeze(-1)  # (B, T, n)
        err = q - target.reshape(*target.shape[:2], 1)
        w_value = (chose & usable.unsqueeze(-1)).to(q.dtype)
        if self.loss_function == "l2":
            per = err.pow(2)
        else:
            per = torch.nn.functional.smooth_l1_loss(err, torch.zeros_like(err), reduction="none")
        loss_value = (per * w_value).sum() / w_value.sum().clamp_min(1.0)

        # Actor: the exact expectation of the critic's Q under the policy, with an entropy bonus.
        logp, deciding = self._candidate_policy(td, self.actor_network_params)
        deciding = deciding & valid.unsqueeze(-1)
        p = logp.exp() * mask
        entropy = -(p * logp).sum(-1)
        objective = (p * q_all.detach()).sum(-1) + self.entropy_coeff * entropy
        if self.kl_coeff > 0 and self.reference_params is not None:
            with torch.no_grad():
                ref_logp, _ = self._candidate_policy(td, self.reference_params)
            kl = (p * (logp - ref_logp)).sum(-1)
            objective = objective - self.kl_coeff * kl
        w = deciding.to(p.dtype)
        denom = w.sum().clamp_min(1.0)
        loss_actor = -(objective * w).sum() / denom
        with torch.no_grad():
            n_value = w_value.sum().clamp_min(1.0)
            # how far apart the critic puts a robot's candidates: the advantage the actor climbs
            spread = q_all.masked_fill(~mask, -1e9).amax(-1) - q_all.masked_fill(~mask, 1e9).amin(-1)
            info = {
                "q_mean": (q * w_value).sum() / n_value,
                "target_mean": ((q - err) * w_value).sum() / n_value,
                "td_error": (err.abs() * w_value).sum() / n_value,
                "entropy": (entropy * w).sum() / denom,
                "q_spread": (spread * w).sum() / denom,
            }
        return TensorDict({"loss_actor": loss_actor, "loss_value": loss_value, **info}, batch_size=[])

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        td = tensordict
        k = self.tensor_keys
        if td.batch_dims != 2:
            raise ValueError(f"MADDPGLoss expects (B, T) slices, got batch size {tuple(td.batch_size)}")
        valid = td.get(k.valid, None)
        if valid is None:
            valid = torch.ones(td.batch_size, dtype=torch.bool, device=td.device)
        if self.actor_loss == "expected":
            return self._forward_expected(td, valid)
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

        # Actor: its actions into the critics, relaxed (gumbel: straight-through Gumbel-softmax) or
        # as the action probabilities themselves (policy_input: the paper's Q(s, pi(.|s))).
        out = self._actor_logits(td, self.actor_network_params, greedy=True)  # logits only: skip sampling
        logits, mask = out.get(k.logits), out.get(k.action_mask)  # the actor's mask (an input or its own)
        if self.actor_loss == "gumbel":
            relaxed = gumbel_softmax_st(logits, mask, self.gumbel_tau)
        else:
            relaxed = torch.softmax(logits.masked_fill(~mask, float("-inf")), -1)
        relaxed = relaxed * acting.to(logits.dtype)
        q_pi = self._critic(td, relaxed, self.value_network_params.detach())
        loss_actor = -(q_pi * w).sum() / denom
        reg_w = (mask & acting & valid.reshape(*valid.shape, 1, 1)).to(logits.dtype)
        reg = (logits.pow(2) * reg_w).sum() / reg_w.sum().clamp_min(1.0)
        loss_actor = loss_actor + self.logit_reg * reg
        if self.actor_loss == "policy_input" and self.entropy_coeff > 0:
            # 0, not -inf, off the mask: where() would pass 0 * -inf = NaN back to the logits
            logp = torch.log_softmax(logits.masked_fill(~mask, float("-inf")), -1).masked_fill(~mask, 0.0)
            ent = -(relaxed * logp).sum(-1, keepdim=True)
            loss_actor = loss_actor - self.entropy_coeff * (ent * w).sum() / denom

        with torch.no_grad():
            info = {
                "q_mean": (q * w).sum() / denom,
                "target_mean": (target * w_value).sum() / denom_value,
                "td_error": ((err.abs()) * w_value).sum() / denom_value,
                "logit_reg": reg.detach(),
            }
        return TensorDict({"loss_actor": loss_actor, "loss_value": loss_value, **info}, batch_size=[])
