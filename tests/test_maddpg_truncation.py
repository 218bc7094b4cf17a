"""MADDPG's TD target at a time-out: the state after a truncated step has no acting robot, so the
critic never trains on it; no target may bootstrap from it."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import Compose, InitTracker, TransformedEnv

from tbde.envs.keys import ACTING, ACTION, GLOBAL_MAP, IS_INIT, REWARD, TRUNCATED, VALID, next_key
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.networks.config import TBDENetConfig
from tbde.networks.factory import build_actor_critic
from tbde.objectives import MADDPGLoss

SIZE = 40


@pytest.fixture(scope="module")
def truncated_episode(tiny_maps, tiny_world):
    """One episode cut by a 2 s cap, as a (1, T) slice: ((actor, critic), batch)."""
    torch.manual_seed(0)
    model = TBDENetConfig(d_model=16, n_layers=1, n_heads=2, mlp_hidden=[16], lstm_hidden=16, memory="none")
    actor, critic = build_actor_critic(model, (SIZE, SIZE), 2)
    env = ExplorationEnv(tiny_maps, tiny_world(max_time_s=2.0), seed=0)
    env = TransformedEnv(env, Compose(InitTracker()))
    data = env.rollout(100, actor, break_when_any_done=True)
    assert bool(data[next_key(TRUNCATED)][-1]) and not data[next_key(ACTING)][-1].any(), "a time-out"
    batch = data.unsqueeze(0)
    batch[VALID] = torch.ones(batch.shape, dtype=torch.bool)
    batch[IS_INIT] = batch[IS_INIT].clone()
    return (actor, critic), batch


@pytest.mark.parametrize("estimator", ["td0", "td_lambda"])
@pytest.mark.slow
def test_no_target_reads_the_state_after_a_time_out(truncated_episode, estimator):
    (actor, critic), batch = truncated_episode
    loss = MADDPGLoss(actor, critic, value_estimator=estimator, lmbda=0.9)
    other = batch.clone()
    final = next_key(GLOBAL_MAP)
    other[final][:, -1] = 255 - other[final][:, -1]  # a different state after the time-out
    with torch.no_grad():
        torch.manual_seed(1)
        a = loss(batch)["loss_value"]
        torch.manual_seed(1)
        b = loss(other)["loss_value"]
        # the critic does see the final state in a step that bootstraps from it (this is no no-op)
        moved = other.clone()
        moved[final][:, -2] = 255 - moved[final][:, -2]
        torch.manual_seed(1)
        c = loss(moved)["loss_value"]
    assert torch.equal(a, b), "the value loss must not depend on the state after a time-out"
    assert not torch.equal(a, c)


def test_the_steps_before_a_time_out_still_train(truncated_episode):
    (actor, critic), batch = truncated_episode
    loss = MADDPGLoss(actor, critic, value_estimator="td_lambda", lmbda=1.0, gamma=0.9, reward_scale=1.0)
    with torch.no_grad():
        target, usable = loss._target(batch)
        nxt = batch["next"].clone(False)
        out = loss._actor_logits(nxt, loss.target_actor_network_params, greedy=True)
        a = torch.where(nxt[ACTING].squeeze(-1), out[ACTION], -1)
        next_q = loss._critic(nxt, a, loss.target_value_network_params)
    assert usable[0, :-1].all() and not usable[0, -1], "only the step into the time-out is left out"
    # lambda = 1 stops one step early: the step before the time-out bootstraps from the state it
    # reaches (which has actors), and the steps before it sum their rewards up to there
    r = batch[next_key(REWARD)][0]
    expect = r[-2] + 0.9 * next_q[0, -2]
    assert torch.allclose(target[0, -2], expect, atol=1e-5)
    for t in range(batch.shape[1] - 3, -1, -1):
        expect = r[t] + 0.9 * expect
        assert torch.allclose(target[0, t], expect, atol=1e-4)
