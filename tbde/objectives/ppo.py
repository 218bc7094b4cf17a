"""PPO for the candidate policy: TorchRL's ``ClipPPOLoss`` with ``GAE``, a centralised value critic.

The actor is the candidate policy's ``ProbabilisticActor`` (a masked categorical per robot); the
critic `tbde.networks.candidate_ranker.CandidateValue` gives each robot's V from the server's view and the
true coverage (privileged; the actors never see it). With decisions in turn (``model.turns``) one
robot acts per env step; a robot that is not acting has a one-cell placeholder mask, so its
log-probability is exactly 0 under every policy: its ratio is 1 and no gradient reaches it. The
team reward is shared, so every robot's advantage is the team's, as in TorchRL's MAPPO example.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from tbde.envs import keys
from tbde.objectives.config import PPOConfig


def make_ppo_loss(actor, critic, cfg: PPOConfig) -> ClipPPOLoss:
    """The ``ClipPPOLoss`` over the team's per-robot keys, with its GAE estimator."""
    loss = ClipPPOLoss(
        actor, critic,
        clip_epsilon=cfg.clip_epsilon,
        entropy_coeff=cfg.entropy_coeff,
        critic_coeff=cfg.critic_coeff,
        loss_critic_type="smooth_l1",
        normalize_advantage=cfg.normalize_advantage,
        # the advantage is (B, n, 1): one mean and std over the minibatch and every robot together
        # (one team reward, one shared actor: the robots are exchangeable). Excluding the size-1 last
        # dim keeps exactly those joint statistics and tells TorchRL the agent dim is meant to be pooled.
        normalize_advantage_exclude_dims=(-1,),
    )
    loss.set_keys(
        action=keys.ACTION, sample_log_prob=keys.ACTION_LOG_PROB, value=keys.STATE_VALUE,
        advantage=keys.ADVANTAGE, value_target=keys.VALUE_TARGET, reward=keys.REWARD,
        done=keys.AGENT_DONE, terminated=keys.AGENT_TERMINATED,
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=cfg.gamma, lmbda=cfg.lmbda)
    return loss


def prepare_batch(loss: ClipPPOLoss, batch: TensorDictBase, reward_scale: float) -> TensorDictBase:
    """A collector batch (T,) ready for the loss: done flags per robot, scaled rewards, GAE.

    The env's done flags are the team's (root); GAE reads them per robot, like the reward. A time-out
    (truncated) ends the task as termination does: the value critic sees the clock, and after the cap no
    reward follows; the state after it has no acting robot, which the critic never trains on, so GAE must
    not bootstrap from it (as MADDPG's target does not)."""
    nxt = batch.get("next")
    shape = nxt.get(keys.REWARD).shape
    ended = nxt.get(keys.TERMINATED) | nxt.get(keys.TRUNCATED)
    for agent_key, team in ((keys.AGENT_DONE, nxt.get(keys.DONE)), (keys.AGENT_TERMINATED, ended)):
        nxt.set(agent_key, team.unsqueeze(-2).expand(shape))
    nxt.set(keys.REWARD, nxt.get(keys.REWARD) * reward_scale)
    with torch.no_grad():
        loss.value_estimator(batch, params=loss.critic_network_params,
                             target_params=loss.target_critic_network_params)
    return batch
