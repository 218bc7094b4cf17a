"""MADDPG's per-candidate form: one Q per candidate from the joint state, the actor on sum_j pi_j Q_j,
the team's TD target from the target policy's expectation, the collectors' epsilon exploration."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.envs import InitTracker, TransformedEnv

from tbde.envs import keys
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.networks.candidate_q import CANDIDATE_Q_IN_KEYS
from tbde.networks.config import CandidatesConfig, TBDENetConfig
from tbde.networks.factory import action_mask_key, build_actor, build_critic
from tbde.networks.memory import primer
from tbde.objectives import MADDPGLoss
from tbde.training.exploration import EpsilonActions
from tbde.training.replay import make_replay_buffer, mark_segments
from tbde.world.candidate_tokens import FEATURES

MODEL = CandidatesConfig(d_model=16, n_layers=1, n_heads=2, mlp_hidden=[16], candidates=8)
PATH = FEATURES.index("path_m")


class NearestIsBest(torch.nn.Module):
    """A fixed critic: Q_j = -10 * (candidate j's path length), so the nearest candidate is the best."""

    def forward(self, *inputs):
        feats, mask = inputs[-3], inputs[-1]
        return (-10.0 * feats[..., PATH]).masked_fill(~mask, 0.0)


def _fixed_critic():
    return TensorDictModule(NearestIsBest(), in_keys=CANDIDATE_Q_IN_KEYS, out_keys=[keys.CANDIDATE_Q])


@pytest.fixture(scope="module")
def batch(tiny_maps, tiny_world):
    """(B, T) slices of a candidate-policy rollout, decisions in turn, 2 robots."""
    torch.manual_seed(0)
    actor = build_actor(MODEL, (40, 40), 2)
    env = TransformedEnv(ExplorationEnv(tiny_maps, tiny_world(n_robots=2), seed=0, candidates=8, turns=True),
                         InitTracker())
    replay = make_replay_buffer(256, batch_size=64, slice_len=2, map_shape=(40, 40), seed=0)
    replay.extend(mark_segments(env.rollout(96, actor, break_when_any_done=False)))
    return replay.sample()


def _nearest_probability(loss, batch) -> float:
    """The actor's mean probability of the nearest candidate, over the deciding robots."""
    with torch.no_grad():
        logp, deciding = loss._candidate_policy(batch, loss.actor_network_params)
    path = batch.get(keys.CANDIDATE_FEATURES)[..., PATH].masked_fill(~batch.get(keys.CANDIDATE_MASK), 1e9)
    nearest = logp.exp().gather(-1, path.argmin(-1, keepdim=True)).squeeze(-1)
    return float(nearest[deciding].mean())


def test_the_per_candidate_critic_scores_each_candidate_from_the_joint_state(batch):
    critic = build_critic(MODEL, (40, 40), 2, per_candidate=True)
    q = critic(batch.clone()).get(keys.CANDIDATE_Q)
    mask = batch.get(keys.CANDIDATE_MASK)
    assert q.shape == mask.shape  # (B, T, n, k)
    assert (q[~mask] == 0).all() and q[mask].std() > 0
    # the clock is privileged state the critic reads: another time gives other values
    later = batch.clone()
    later.set(keys.METRIC_TIME_S, later.get(keys.METRIC_TIME_S) + 50.0)
    assert not torch.allclose(critic(later).get(keys.CANDIDATE_Q)[mask], q[mask])
    # a padded candidate's features are never read
    noisy = batch.clone()
    feats = noisy.get(keys.CANDIDATE_FEATURES)
    noisy.set(keys.CANDIDATE_FEATURES, torch.where(mask.unsqueeze(-1), feats, torch.randn_like(feats)))
    torch.testing.assert_close(critic(noisy).get(keys.CANDIDATE_Q), q)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_actor_climbs_the_expected_q(batch, sign):
    """Actor-only steps on sum_j pi_j Q_j with a critic that prefers the nearest candidate: its
    probability rises; with the gradient's sign flipped it falls (so the loss, not chance, moves it)."""
    torch.manual_seed(1)
    loss = MADDPGLoss(build_actor(MODEL, (40, 40), 2), _fixed_critic(), entropy_coeff=0.0)
    before = _nearest_probability(loss, batch)
    opt = torch.optim.Adam(list(loss.actor_network_params.values(True, True)), lr=3e-3)
    for _ in range(40):
        opt.zero_grad()
        (sign * loss(batch)["loss_actor"]).backward()
        opt.step()
    after = _nearest_probability(loss, batch)
    if sign > 0:
        assert after > max(0.85, before + 0.1), (before, after)
    else:
        assert after < before - 0.1, (before, after)


def test_the_kl_term_holds_the_actor_near_its_warm_start(batch):
    torch.manual_seed(1)
    moved = {}
    for kl in (0.0, 100.0):
        loss = MADDPGLoss(build_actor(MODEL, (40, 40), 2), _fixed_critic(), entropy_coeff=0.0, kl_coeff=kl)
        loss.set_reference()
        before = _nearest_probability(loss, batch)
        opt = torch.optim.Adam(list(loss.actor_network_params.values(True, True)), lr=3e-3)
        for _ in range(20):
            opt.zero_grad()
            loss(batch)["loss_actor"].backward()
            opt.step()
        moved[kl] = _nearest_probability(loss, batch) - before
    assert moved[0.0] > 0.05 and abs(moved[100.0]) < 0.2 * moved[0.0], moved


def test_the_target_is_the_reward_plus_the_target_policys_expected_q(batch):
    """TD(0), step discount: y = mean reward + gamma * mean over the next deciding robots of
    sum_j pi'_j Q'_j, cut at the episode's end."""
    loss = MADDPGLoss(build_actor(MODEL, (40, 40), 2), _fixed_critic(), gamma=0.9, reward_scale=1.0)
    target, usable = loss._expected_target(batch)
    nxt = batch.get("next")
    logp, deciding = loss._candidate_policy(nxt, loss.target_actor_network_params)
    q = -10.0 * nxt.get(keys.CANDIDATE_FEATURES)[..., PATH] * nxt.get(keys.CANDIDATE_MASK)
    v = (logp.exp() * nxt.get(keys.CANDIDATE_MASK) * q).sum(-1) * deciding
    v = v.sum(-1) / deciding.sum(-1).clamp_min(1)
    reward = nxt.get(keys.REWARD).mean(-2).squeeze(-1)
    stop = nxt.get(keys.TERMINATED).squeeze(-1)
    expected = reward + 0.9 * v * (~stop)
    torch.testing.assert_close(target.squeeze(-1).squeeze(-1)[usable], expected.detach()[usable])


def test_the_actor_loss_must_fit_the_critic(batch):
    actor = build_actor(MODEL, (40, 40), 2)
    with pytest.raises(ValueError, match="actor_loss=gumbel needs a critic of the joint action"):
        MADDPGLoss(actor, _fixed_critic(), actor_loss="gumbel")
    with pytest.raises(ValueError, match="actor_loss=expected needs the per-candidate critic"):
        MADDPGLoss(actor, build_critic(MODEL, (40, 40), 2), actor_loss="expected")
    with pytest.raises(ValueError, match="a per-candidate critic needs a model with frontier candidates"):
        build_critic(TBDENetConfig(), (40, 40), 2, per_candidate=True)
    assert MADDPGLoss(actor, _fixed_critic()).actor_loss == "expected"  # auto
    assert MADDPGLoss(actor, build_critic(MODEL, (40, 40), 2)).actor_loss == "gumbel"


@pytest.mark.parametrize("actor_loss", ["policy_input", "gumbel"])
def test_the_joint_critic_forms_give_finite_gradients_with_the_entropy_term(batch, actor_loss):
    """policy_input (the paper's Q(s, pi)) and gumbel through the joint critic: the actor's gradient is
    finite and nonzero (masked cells once sent 0 * -inf = NaN back through the entropy term)."""
    torch.manual_seed(2)
    loss = MADDPGLoss(build_actor(MODEL, (40, 40), 2), build_critic(MODEL, (40, 40), 2),
                      actor_loss=actor_loss, entropy_coeff=0.01)
    loss.set_keys(action_mask=action_mask_key(MODEL))  # as the learner does
    out = loss(batch)
    out["loss_actor"].backward()
    grads = [p.grad for p in loss.actor_network_params.values(True, True) if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_epsilon_actions_draw_uniformly_from_the_mask_for_deciding_robots_only():
    torch.manual_seed(0)
    mask = torch.zeros(3, 10, dtype=torch.bool)
    mask[0, [2, 5, 7]] = True
    mask[1, [1]] = True
    mask[2, [3, 4]] = True
    acting = torch.tensor([[True], [True], [False]])
    counts = torch.zeros(10)
    module = EpsilonActions(1.0, keys.ACTION_MASK)
    for _ in range(600):
        td = TensorDict({keys.ACTION: torch.tensor([5, 1, 9]), keys.ACTION_MASK: mask, keys.ACTING: acting})
        out = module(td).get(keys.ACTION)
        assert out[1] == 1 and out[2] == 9  # a single choice; a robot that does not decide keeps its own
        counts[out[0]] += 1
    assert counts[[2, 5, 7]].sum() == 600 and counts[[2, 5, 7]].min() > 150  # ~200 each
    td = TensorDict({keys.ACTION: torch.tensor([5, 1, 9]), keys.ACTION_MASK: mask, keys.ACTING: acting})
    assert EpsilonActions(0.0, keys.ACTION_MASK)(td).get(keys.ACTION).tolist() == [5, 1, 9]
    with pytest.raises(ValueError, match="epsilon must be in"):
        EpsilonActions(1.5, keys.ACTION_MASK)


@pytest.mark.parametrize("model", ["pointer", "pointer_per_robot"])
def test_the_deciding_rows_alone_give_the_same_losses_and_gradients(tiny_maps, tiny_world, model):
    """The per-candidate form runs TBDE-Net's towers on the deciding robots' rows only (only_rows): its losses
    and gradients are those of the forward over every robot, and its towers see one row per decision.
    (The candidate ranker has no per-robot towers: one network over the team.)"""
    from tbde.networks.agents import AgentStack

    torch.manual_seed(0)
    shared = model != "pointer_per_robot"
    cfg = TBDENetConfig(d_model=16, n_layers=1, n_heads=2, mlp_hidden=[16], head_type="pointer", candidates=8,
                        lstm_hidden=8, share_params=shared)
    actor, critic = build_actor(cfg, (40, 40), 3), build_critic(cfg, (40, 40), 3, per_candidate=True)
    env = TransformedEnv(ExplorationEnv(tiny_maps, tiny_world(n_robots=3), seed=0, candidates=8, turns=True),
                         InitTracker())
    env.append_transform(primer(actor, 3))
    replay = make_replay_buffer(256, batch_size=32, slice_len=4, map_shape=(40, 40), seed=0)
    with torch.no_grad():  # as the collectors run it: no graph in the stored recurrent states
        replay.extend(mark_segments(env.rollout(64, actor, break_when_any_done=False)))
    batch = replay.sample()
    acting = batch.get(keys.ACTING).squeeze(-1)
    assert 0 < acting.sum() < acting.numel()  # in turn: some robots of each step wait

    loss = MADDPGLoss(actor, critic, actor_loss="expected", entropy_coeff=0.01, kl_coeff=0.5)
    loss.set_reference()
    seen = []  # the rows each copy of the actor's first tower ran on
    stack = next(m for m in actor.modules() if isinstance(m, AgentStack))
    fd = stack.feature_dims
    hooks = [c.register_forward_hook(lambda m, args, out: seen.append(args[0].shape[:-fd].numel()))
             for c in stack.copies]

    def run(rows_only):
        loss.deciding_rows_only = rows_only
        for p in loss.parameters():
            p.grad = None
        seen.clear()
        out = loss(batch.clone())
        (out["loss_actor"] + out["loss_value"]).backward()
        grads = {n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None}
        return out, grads, list(seen)

    full, g_full, shapes_full = run(False)
    rows, g_rows, shapes_rows = run(True)
    for h in hooks:
        h.remove()
    for key in ("loss_actor", "loss_value", "entropy", "q_spread"):
        torch.testing.assert_close(rows[key], full[key], rtol=1e-5, atol=1e-6)
    assert g_rows.keys() == g_full.keys() and len(g_full) > 0
    for name in g_full:
        torch.testing.assert_close(g_rows[name], g_full[name], rtol=1e-4, atol=1e-6)
    # the towers ran on the deciding rows alone: each of the three actor passes (online, target, reference)
    assert sum(shapes_rows) < sum(shapes_full) / 2
