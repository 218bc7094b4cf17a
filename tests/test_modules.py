"""TBDE-Net modules: channels, encoders, policy (masked actor, LSTM), critic."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.modules import set_recurrent_mode

from tbde.networks import (
    CriticChannels,
    PolicyChannels,
    TransformerMFE,
    make_critic,
    make_encoder,
    make_policy,
    primer,
)

SMALL = dict(d_model=32, n_layers=1, n_heads=2, mlp_hidden=(32,),
             head_kwargs=dict(seed_shape=(2, 8, 8), deconv_channels=(4,)))


def make_obs(batch=(1,), n=2, h=24, w=24, seed=0):
    g = torch.Generator().manual_seed(seed)
    lm = torch.tensor([0, 100, 200], dtype=torch.uint8)[torch.randint(0, 3, (*batch, n, h, w), generator=g)]
    mask = torch.rand(*batch, n, h * w, generator=g) < 0.02
    mask[..., 5] = True
    cells = torch.randint(0, min(h, w), (*batch, n, 2), generator=g)
    goals = torch.randint(-1, min(h, w), (*batch, n, 2), generator=g)
    agents = TensorDict(
        {
            "observation": {
                "local_map": lm,
                "cell": cells,
                "teammate_cell": cells.unsqueeze(-3).expand(*batch, n, n, 2).clone(),
                "teammate_goal": goals.unsqueeze(-3).expand(*batch, n, n, 2).clone(),
            },
            "action_mask": mask,
        },
        batch_size=(*batch, n),
    )
    state = {"global_map": lm[..., 0, :, :], "cells": cells, "goals": goals}
    return TensorDict({"agents": agents, "state": state, "is_init": torch.ones(*batch, 1, dtype=torch.bool)},
                      batch_size=batch)


@pytest.mark.slow
def test_paper_sizes_one_forward():
    torch.manual_seed(0)
    td = make_obs(h=222, w=222)
    policy, critic = make_policy(n_agents=2), make_critic(n_agents=2)
    mask = td["agents", "action_mask"]
    with torch.no_grad():
        for it in (InteractionType.RANDOM, InteractionType.DETERMINISTIC):
            with set_interaction_type(it):
                out = policy(td.clone())
            a = out["agents", "action"]
            assert a.shape == (1, 2) and out["agents", "logits"].shape == (1, 2, 222 * 222)
            assert mask.gather(-1, a.unsqueeze(-1)).all()
        dist = policy.get_dist(td.clone())
        assert dist.logits.shape[-1] == 49284
        assert torch.isclose(dist.probs[~mask].sum(), torch.tensor(0.0))
        if it == InteractionType.DETERMINISTIC:
            assert torch.equal(a, dist.logits.argmax(-1))
        q = critic(out)["agents", "state_action_value"]
    assert q.shape == (1, 2, 1) and torch.isfinite(q).all()


def test_policy_channels_content():
    h, w, n = 4, 5, 3
    lm = torch.zeros(n, h, w, dtype=torch.uint8)
    lm[:, 0] = 200
    lm[:, 1, :2] = 100
    cell = torch.tensor([[0, 0], [1, 4], [3, 3]])
    tc = torch.tensor([[[0, 0], [1, 4], [-1, -1]], [[0, 1], [1, 4], [3, 3]], [[-1, -1], [-1, -1], [3, 3]]])
    tg = torch.full((n, n, 2), -1)
    tg[0, 1] = torch.tensor([2, 2])
    tg[0, 0] = torch.tensor([3, 0])  # its own goal: not a teammate target
    mask = torch.zeros(n, h * w, dtype=torch.bool)
    mask[0, [3, 7]] = True
    x = PolicyChannels()(lm, cell, tc, tg, mask)
    assert x.shape == (n, 7, h, w) and x.dtype == torch.float32
    assert torch.equal(x[:, 0], (lm == 0).float()) and torch.equal(x[:, 1], (lm == 200).float())
    assert torch.equal(x[:, 2], (lm == 100).float())
    def ones(layer):
        return {tuple(v) for v in layer.nonzero().tolist()}
    assert [ones(x[i, 3]) for i in range(n)] == [{(0, 0)}, {(1, 4)}, {(3, 3)}]
    assert ones(x[0, 4]) == {(0, 3), (1, 2)} and x[1:, 4].sum() == 0
    assert ones(x[0, 5]) == {(1, 4)}
    assert ones(x[1, 5]) == {(0, 1), (3, 3)}
    assert ones(x[2, 5]) == set()
    assert ones(x[0, 6]) == {(2, 2)} and x[1:, 6].sum() == 0


def test_critic_channels_content():
    h, w = 4, 5
    gm = torch.zeros(h, w, dtype=torch.uint8)
    gm[2] = 200
    gm[3, 0] = 100
    cells = torch.tensor([[0, 0], [1, 1], [2, 2]])
    goals = torch.tensor([[3, 4], [-1, -1], [0, 4]])
    mask = torch.zeros(3, h * w, dtype=torch.bool)
    mask[1, 9] = True
    actions = torch.tensor([4, 9, 4])
    x = CriticChannels()(gm.unsqueeze(0), cells.unsqueeze(0), goals.unsqueeze(0), mask.unsqueeze(0),
                         actions.unsqueeze(0))[0]
    assert x.shape == (3, 8, h, w)
    for i in range(3):
        assert torch.equal(x[i, 0], (gm == 0).float()) and torch.equal(x[i, 1], (gm == 200).float())
        assert torch.equal(x[i, 2], (gm == 100).float())
    def ones(layer):
        return {tuple(v) for v in layer.nonzero().tolist()}
    assert [ones(x[i, 3]) for i in range(3)] == [{(0, 0)}, {(1, 1)}, {(2, 2)}]
    assert ones(x[1, 4]) == {(1, 4)} and x[0, 4].sum() == 0
    assert ones(x[0, 5]) == {(1, 1), (2, 2)} and ones(x[2, 5]) == {(0, 0), (1, 1)}
    assert ones(x[0, 6]) == {(0, 4)} and ones(x[1, 6]) == {(3, 4), (0, 4)} and ones(x[2, 6]) == {(3, 4)}
    for i in range(3):
        assert ones(x[i, 7]) == {(0, 4), (1, 4)}
    soft = torch.nn.functional.one_hot(actions, h * w).float()
    x2 = CriticChannels()(gm, cells, goals, mask, soft)
    assert torch.equal(x2[:, :7], x[:, :7])
    assert torch.equal(x2[0, 7].flatten()[[4, 9]], torch.tensor([2.0, 1.0]))


def test_lstm_step_by_step_equals_sequence():
    torch.manual_seed(0)
    policy = make_policy(map_size=(24, 24), memory="lstm", n_agents=2, **SMALL)
    T = 5
    steps = [make_obs(seed=t) for t in range(T)]
    for t, s in enumerate(steps):
        s["is_init"][:] = t in (0, 3)  # a reset in the middle of the sequence
    carried, logits, states = None, [], []
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for s in steps:
            s = s.clone()
            if carried is not None:
                s["agents"].update(carried)
            states.append(s["agents"].select("recurrent_state_h", "recurrent_state_c", strict=False).clone())
            out = policy(s)
            logits.append(out["agents", "logits"])
            carried = out["next", "agents"].select("recurrent_state_h", "recurrent_state_c")
        seq = torch.stack(steps, dim=1)  # root (1, T), agents (1, T, 2)
        zeros = torch.zeros(1, T, 2, 1, 32)
        seq["agents", "recurrent_state_h"], seq["agents", "recurrent_state_c"] = zeros, zeros.clone()
        with set_recurrent_mode(True):
            out = policy(seq)
    torch.testing.assert_close(out["agents", "logits"], torch.stack(logits, 1), atol=1e-5, rtol=1e-4)
    assert primer(policy).primers["agents", "recurrent_state_h"].shape == (2, 1, 32)


@pytest.mark.parametrize("encoder", ["transformer", "cnn"])
@pytest.mark.parametrize("memory", ["lstm", "none"])
def test_every_combination_backward(encoder, memory):
    torch.manual_seed(0)
    policy = make_policy(map_size=(24, 24), encoder=encoder, memory=memory, n_agents=2, **SMALL)
    critic = make_critic(map_size=(24, 24), encoder=encoder, n_agents=2, d_model=32, n_layers=1, n_heads=2,
                         mlp_hidden=(32,), head_hidden=(16,))
    td = policy(make_obs(batch=(3,)))
    q = critic(td)["agents", "state_action_value"]
    assert q.shape == (3, 2, 1)
    loss = td["agents", "logits"].logsumexp(-1).sum() + q.sum()
    loss.backward()
    for p in list(policy.parameters()) + list(critic.parameters()):
        assert p.grad is not None and torch.isfinite(p.grad).all()


@pytest.mark.parametrize("size", [(100, 100), (25, 31)])
def test_other_map_sizes_are_padded(size):
    torch.manual_seed(0)
    mfe = TransformerMFE(7, map_size=size, grid=3, d_model=16, n_layers=1, n_heads=2)
    assert (mfe.ph * 3, mfe.pw * 3) == (-(-size[0] // 3) * 3, -(-size[1] // 3) * 3)
    x = torch.rand(2, 3, 7, *size)
    assert mfe(x).shape == (2, 3, 16)
    p = mfe.patches(x.flatten(0, 1))
    assert p.shape == (6, 9, 7 * mfe.ph * mfe.pw)
    flat = make_encoder("transformer", 7, size, grid=3, d_model=16, n_layers=1, n_heads=2, pool="flatten")
    assert flat(x).shape == (2, 3, 9 * 16)
    policy = make_policy(map_size=size, memory="none", n_agents=2, **SMALL)
    out = policy(make_obs(h=size[0], w=size[1]))
    assert out["agents", "logits"].shape == (1, 2, size[0] * size[1])


# ------------------------------------------------------------------ path-length inputs (not in the paper)
def test_distance_layers_and_action_features():
    from tbde.networks.critic import action_features

    h, w, n = 4, 5, 2
    lm = torch.full((n, h, w), 200, dtype=torch.uint8)
    cell = torch.tensor([[0, 0], [3, 4]])
    tc = torch.full((n, n, 2), -1)
    mask = torch.zeros(n, h * w, dtype=torch.bool)
    mask[0, [3, 7]] = True
    mask[1, 19] = True  # robot 1 is not acting: the placeholder at its own cell
    dist = torch.zeros(n, h * w)
    dist[0, [3, 7]] = torch.tensor([3.0, 4.0])
    x = PolicyChannels(distances=True)(lm, cell, tc, tc, mask, dist)
    assert x.shape == (n, 8, h, w)
    assert torch.equal(x[0, 7].flatten(), dist[0] / 5) and x[1, 7].sum() == 0
    with pytest.raises(ValueError, match="target_distance"):
        PolicyChannels(distances=True)(lm, cell, tc, tc, mask)
    goals = torch.tensor([[-1, -1], [2, 2]])
    y = CriticChannels(distances=True)(lm[0], cell, goals, mask, torch.tensor([7, -1]), dist)
    assert y.shape == (n, 9, h, w) and torch.equal(y[0, 8].flatten(), dist[0] / 5)

    goal_dist = torch.tensor([[0.0], [6.5]])
    f = action_features(torch.tensor([7, -1]), cell, (h, w), dist, goal_dist).reshape(n, 6)
    # robot 0 travels to its chosen target (4 cells), robot 1 keeps its goal (6.5 cells still to go)
    assert f[:, 5].tolist() == pytest.approx([4.0 / 10, 6.5 / 10])  # in TRAVEL_UNIT_CELLS
    relaxed = torch.nn.functional.one_hot(torch.tensor([7, 0]), h * w).float() * torch.tensor([[1.0], [0.0]])
    relaxed.requires_grad_(True)
    g = action_features(relaxed, cell, (h, w), dist, goal_dist).reshape(n, 6)
    assert torch.allclose(g.detach(), f)  # cell index and one-hot agree
    g[0, 5].backward()  # d(chosen path length)/d(action) = every target's path length
    assert torch.allclose(relaxed.grad[0], dist[0] / 10)


@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_skip_head_logit_follows_the_cell_it_is_at(scale):
    """With head.skip a cell's logit sees that cell's input layers: changing one target's path
    length changes logits only within the last conv's 3 x 3 window around it."""
    torch.manual_seed(0)
    head = {**SMALL["head_kwargs"], "skip": True, "skip_distance_scale": scale}
    actor = make_policy(map_size=(24, 24), memory="none", n_agents=2, distances=True,
                        **{**SMALL, "head_kwargs": head})
    td = make_obs(batch=(1,))
    dist = torch.zeros(1, 2, 24 * 24)
    dist[0, 0, 5] = 10.0
    td["agents", "observation", "target_distance"] = dist
    from tbde.networks import SkipHead

    head = next(m for m in actor.modules() if isinstance(m, SkipHead))
    out = head.heads[0].out
    assert (out.weight[:, -8:] == 0).all()  # the input layers' weights start at zero
    with torch.no_grad():
        out.weight[:, :-1] = 0.0  # isolate the path-length input (last layer)
        out.weight[0, -1, 1, 1] = -1.0  # centre tap: logit = -scale x distance in cells
        a = actor(td.clone())["agents", "logits"]
        td["agents", "observation", "target_distance"][0, 0, 5] = 2.0
        b = actor(td.clone())["agents", "logits"]
    diff = (a - b)[0, 0].reshape(24, 24).abs() > 1e-6
    assert diff.nonzero().tolist() == [[0, 5]]
    assert (a - b)[0, 0, 5].item() == pytest.approx(-8.0 * scale)
    assert torch.equal(a[0, 1], b[0, 1])  # robot 1's own head is untouched


def test_linear_travel_term_starts_at_zero_and_carries_the_travel_slope():
    """model.critic.linear_travel: Q_i + sum_j w_ij travel_j, weights zero at the start (the plain
    critic's value), and with w set the actor's gradient on each target is w x its path length."""
    torch.manual_seed(0)
    kw = dict(d_model=16, n_layers=1, n_heads=2, mlp_hidden=(16,), head_hidden=(8,), n_agents=2,
              distances=True)
    plain = make_critic(map_size=(24, 24), **kw)
    torch.manual_seed(0)
    lin = make_critic(map_size=(24, 24), linear_travel=True, **kw)
    td = make_obs(batch=(3,))
    dist = torch.rand(3, 2, 24 * 24) * 30
    td["agents", "observation", "target_distance"] = dist
    td["state", "goal_distance"] = torch.rand(3, 2, 1) * 30
    td["agents", "action"] = torch.tensor([[5, -1]] * 3)
    q0 = plain(td.clone())["agents", "state_action_value"]
    assert torch.equal(lin(td.clone())["agents", "state_action_value"], q0)  # zero-init: same critic
    stack = lin.module.linear_travel
    with torch.no_grad():
        stack[0].weight.copy_(torch.tensor([[-1.0, -0.5]]))
        stack[1].weight.copy_(torch.tensor([[0.0, -2.0]]))
    q = lin(td.clone())["agents", "state_action_value"]
    travel = torch.stack([dist[:, 0, 5], td["state", "goal_distance"][:, 1, 0]], -1) / 10  # TRAVEL_UNIT
    expected = torch.stack([-travel[:, 0] - 0.5 * travel[:, 1], -2.0 * travel[:, 1]], -1).unsqueeze(-1)
    assert torch.allclose(q - q0, expected, atol=1e-5)
    with pytest.raises(ValueError, match="linear_travel needs distances"):
        make_critic(map_size=(24, 24), linear_travel=True, **{**kw, "distances": False})


def test_unknown_critic_keys_are_named():
    from tbde.networks.factory import build_actor_critic

    cfg = dict(name="x", encoder="transformer", memory="none", share_params=False, distances=False,
               d_model=16, n_layers=1, n_heads=2, grid=3, pool="mean", mlp_hidden=[16], lstm_hidden=None,
               head={"seed_shape": [2, 8, 8], "deconv_channels": [4]}, critic={"linear_travl": True})
    with pytest.raises(ValueError, match=r"unknown model.critic keys \['linear_travl'\]"):
        build_actor_critic(cfg, (24, 24), 2)


def test_lstm_memory_advances_only_on_the_robots_own_decisions():
    """A robot that is not acting keeps its recurrent state (a teammate's decision step is not its
    event); the decision age is an input; the sequence form equals the steps with the same gates."""
    from tensordict import TensorDict

    from tbde.networks.memory import AgentLSTM

    torch.manual_seed(0)
    lstm = AgentLSTM(6, 5, n_agents=2)
    T = 4
    acting = torch.tensor([[True, False], [False, True], [True, True], [False, False]])

    def step_td(t, h, c, age=1.0):
        return TensorDict({
            "agents": TensorDict({"embedding": torch.randn(2, 6, generator=torch.Generator().manual_seed(t)),
                                  "acting": acting[t].reshape(2, 1),
                                  "observation": TensorDict({"decision_age": torch.full((2, 1), age)}, [2]),
                                  "recurrent_state_h": h, "recurrent_state_c": c}, [2]),
            "is_init": torch.tensor([t == 0]),
        }, [])

    h = c = torch.zeros(2, 1, 5)
    steps, states = [], []
    for t in range(T):
        td = step_td(t, h, c)
        steps.append(td.clone())
        out = lstm(td)
        h1, c1 = out["next", "agents", "recurrent_state_h"], out["next", "agents", "recurrent_state_c"]
        for i in range(2):
            moved = not torch.equal(h1[i], h[i])
            assert moved == bool(acting[t, i]), (t, i)
        h, c = h1, c1
        states.append(h1)
    # the elapsed time since the robot's decision is an input: another age, another state
    other = lstm(step_td(0, torch.zeros(2, 1, 5), torch.zeros(2, 1, 5), age=30.0))
    assert not torch.equal(other["next", "agents", "recurrent_state_h"][0], states[0][0])
    seq = torch.stack(steps, 0).unsqueeze(0)  # root (1, T), agents (1, T, 2)
    with set_recurrent_mode(True):
        out = lstm(seq)
    torch.testing.assert_close(out["next", "agents", "recurrent_state_h"][0], torch.stack(states, 0))
    # a sequence starts from its stored state even at "is_init" (the loss's next-step stream does);
    # a single step at "is_init" starts from zeros (an env reset)
    stored = torch.randn(2, 1, 5)
    first = step_td(2, stored, stored.clone())  # both robots act
    first["is_init"] = torch.tensor([True])
    with set_recurrent_mode(True):
        seq_out = lstm(torch.stack([first.clone()], 0).unsqueeze(0))
    seq_out = seq_out["next", "agents", "recurrent_state_h"][0, 0]
    resumed = first.clone()
    resumed["is_init"] = torch.tensor([False])
    torch.testing.assert_close(seq_out, lstm(resumed)["next", "agents", "recurrent_state_h"])
    fresh = step_td(2, torch.zeros(2, 1, 5), torch.zeros(2, 1, 5))
    fresh["is_init"] = torch.tensor([False])
    torch.testing.assert_close(lstm(first.clone())["next", "agents", "recurrent_state_h"],
                               lstm(fresh)["next", "agents", "recurrent_state_h"])
