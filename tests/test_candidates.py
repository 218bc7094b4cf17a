"""The frontier-candidate policy (issue 11): tokens hold only what the robot knows, masks are exact,
one set of weights runs any map size and team size, and behaviour cloning reaches its teacher."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tbde.envs.keys import CANDIDATE_ACTION_MASK, CANDIDATE_CELLS, CANDIDATE_MASK
from tbde.envs.observation import observation_tensordict, observe
from tbde.envs.schema import EnvOptions
from tbde.methods import NearestFrontier, PolicyMethod
from tbde.methods.episode import run_episode
from tbde.networks.candidate_ranker import make_candidate_actor_critic
from tbde.training.warm_start import AGREEMENT_WINDOW, DAggerWarmStart
from tbde.world import ExplorationWorld, WorldConfig
from tbde.world.candidate_tokens import CAP, CandidateBuilder
from tbde.world.shortest_paths import PathsFrom, Planner


def _advance(world, steps):
    nf = NearestFrontier()
    nf.reset(world.n)
    for _ in range(steps):
        if world.done:
            break
        world.step(nf.goals(world))


def test_teammate_features_use_only_what_was_last_heard(small_map):
    world = ExplorationWorld(small_map(5), WorldConfig(n_robots=2, sensor_range_m=4.0, comm_range_m=0.0,
                                                       start_spread_m=None), seed=1)
    world.reset()
    builder, stale = CandidateBuilder(gain=False), 0
    for _ in range(12):
        if world.done:
            break
        for i in world.asking:
            view = world.view(i)
            feats, cells, mask = builder.tokens(view, {}, 16)
            j = 1 - i
            heard = world.teammates(i)["cell"][j]
            stale += int(not np.array_equal(heard, world.cells()[j]))
            expected = np.full(mask.sum(), CAP, dtype=np.float32)
            if heard[0] >= 0 and view.targets.paths.traversable[heard[0], heard[1]]:
                paths = PathsFrom(Planner(view.local_map.shape), view.targets.paths.traversable,
                                  int(heard[0]) * world.w + int(heard[1]))
                expected = np.minimum(paths.distances(cells[mask]) * view.resolution / 10, CAP)
            np.testing.assert_allclose(feats[mask, 6], expected, rtol=1e-5)
        _advance(world, 1)
    assert stale > 0  # the teammate moved away from where it was last heard: the test saw that case


def test_candidates_are_the_nearest_targets_and_the_masks_are_exact(small_map):
    world = ExplorationWorld(small_map(2), WorldConfig(n_robots=3, sensor_range_m=4.0), seed=0)
    world.reset()
    _advance(world, 3)
    k = 4
    td = observation_tensordict(observe(world, candidates=k))
    actor, _ = make_candidate_actor_critic(d_model=16, n_heads=2, n_layers=1, grid=4, hidden=16)
    with torch.no_grad():
        out = actor(td.clone())
    for i in range(world.n):
        cand, cmask = td[CANDIDATE_CELLS][i], td[CANDIDATE_MASK][i]
        amask = out[CANDIDATE_ACTION_MASK][i]
        if i in world.asking:
            t = world.targets(i)
            order = np.lexsort((t.cells, t.distances))[:k]
            assert cmask.sum() == min(k, len(t))
            assert sorted(cand[cmask].tolist()) == sorted(t.cells[order].tolist())
            assert sorted(torch.nonzero(amask).flatten().tolist()) == sorted(cand[cmask].tolist())
            assert int(out["agents", "action"][i]) in set(cand[cmask].tolist())
        else:
            own = int(world.cells()[i, 0]) * world.w + int(world.cells()[i, 1])
            assert not cmask.any() and torch.nonzero(amask).flatten().tolist() == [own]


@pytest.mark.slow
@pytest.mark.parametrize("size, n", [(64, 2), (250, 5)])
def test_one_set_of_weights_runs_any_map_and_team(size, n, small_map):
    from tbde.world import random_map

    torch.manual_seed(0)
    actor, _ = make_candidate_actor_critic(d_model=16, n_heads=2, n_layers=1, grid=4, hidden=16)
    # built for 2 robots on 64 x 64
    method = PolicyMethod.from_policy(actor, 2, (64, 64), options=EnvOptions(candidates=8, turns=True))
    method.check_task(n, (size, size))
    world = ExplorationWorld(random_map(3, size=size), WorldConfig(n_robots=n, sensor_range_m=3.0,
                                                                   max_time_s=4.0))
    m = run_episode(world, method, seed=0)
    assert m.decisions > 0 and (m.completed or m.truncated)


@pytest.mark.slow
def test_behaviour_cloning_reaches_the_teachers_choices(small_map, small_world):
    torch.manual_seed(0)
    actor, _ = make_candidate_actor_critic(d_model=16, n_heads=2, n_layers=1, grid=4, hidden=32)
    opt = torch.optim.Adam(actor.parameters(), lr=3e-3)
    maps, world = [small_map(s) for s in range(3)], small_world(n_robots=2)

    def dagger(episodes, updates, seed):
        return DAggerWarmStart(maps, world, "nearest_frontier", candidates=8, episodes=episodes,
                               beta_episodes=max(1, episodes // 2), updates_per_episode=updates,
                               batch_size=32, capacity=4000, seed=seed, mask_key=CANDIDATE_ACTION_MASK)

    before = dagger(2, 0, seed=7).run(actor, opt)  # no update: the untrained policy's agreement
    report = dagger(10, 30, seed=0).run(actor, opt)
    after = dagger(2, 0, seed=7).run(actor, opt)
    assert report.samples > 0 and after.agreement >= 0.95 and after.agreement > before.agreement + 0.1
    # the agreement is over a window of decisions across the last episodes, and says how many
    assert after.agreement_decisions > 1 and after.agreement_decisions <= AGREEMENT_WINDOW
    # the run's time budget ends the cloning between episodes
    calls = []
    cut = dagger(10, 1, seed=1).run(actor, opt, out_of_time=lambda: calls.append(1) or len(calls) > 3)
    assert cut.episodes == 3


@pytest.mark.parametrize("override, field", [
    ("model.action_head=pixels", "model.action_head"),
    ("model.share_params=false", "model.share_params"),
    ("trainer.warm_start.teacher=oracle", "trainer.warm_start.teacher"),
    ("trainer.warm_start.team_sizes=[2,9]", "trainer.warm_start.team_sizes"),
])
def test_bad_candidate_settings_are_named(override, field, compose_cfg):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        compose_cfg("train", "model=tbde_candidates", override)


@pytest.mark.slow
@pytest.mark.parametrize("warm_start", [0, 3])
def test_candidate_model_trains_end_to_end(tmp_path, tiny_cfg, warm_start):
    from tbde.training.trainer import train

    out = tmp_path / "run"
    summary = train(tiny_cfg(out, "model=tbde_candidates", "trainer.episodes=4",
                             f"trainer.warm_start.episodes={warm_start}",
                             "trainer.warm_start.beta_episodes=2", "trainer.warm_start.team_sizes=[2,3]"),
                    out)
    assert summary["episodes"] == 4 and summary["updates"] > 0
    if warm_start:  # the summary says what the cloning did
        assert summary["warm_start"]["episodes"] == warm_start and summary["warm_start"]["samples"] > 0
        assert summary["warm_start"]["agreement_decisions"] > 0
    else:
        assert "warm_start" not in summary
    method = PolicyMethod(checkpoint=summary["checkpoint"])
    method.check_task(3, (64, 64))  # team- and map-size agnostic


def test_decisions_in_turn_see_the_claims_of_teammates_in_contact(small_map):
    """Robots asking in the same round decide in turn; a later one's tokens hold the earlier ones'
    fresh goals (only from teammates in contact), never goals chosen after it."""
    torch.manual_seed(0)
    actor, _ = make_candidate_actor_critic(d_model=16, n_heads=2, n_layers=1, grid=4, hidden=16)
    method = PolicyMethod.from_policy(actor, 3, (120, 120), options=EnvOptions(candidates=8, turns=True))
    seen = []
    tokens = method._builder.tokens

    def record(view, fresh, k):
        seen.append((view.robot, dict(fresh)))
        return tokens(view, fresh, k)

    method._builder.tokens = record
    cfg = WorldConfig(n_robots=3, sensor_range_m=4.0, comm_range_m=float("inf"))
    world = ExplorationWorld(small_map(1), cfg, seed=0)
    world.reset()
    method.reset(3)
    assert len(world.asking) == 3  # everyone asks at the start
    goals = method.goals(world)
    # the last round of token building is the third robot's turn: it sees both earlier claims
    last_turn = [fresh for robot, fresh in seen[-3:]]
    first, second, third = world.asking
    assert last_turn[2] == {first: goals[first], second: goals[second]}
    assert all(third not in fresh for _, fresh in seen)


@pytest.mark.slow
@pytest.mark.parametrize("name, size, n", [("tbde_net", 64, 2), ("tbde_net", 222, 3), ("dme_drl", 64, 2),
                                           ("dme_drl", 222, 4)])
def test_the_shipped_checkpoints_load_and_finish_an_episode(name, size, n):
    from tbde.methods import make_method
    from tbde.world import random_map

    method = make_method(name)  # no checkpoint=: the shipped one
    assert method.shipped.is_file()
    lidar = 3.0 if size == 64 else 12.0
    world = ExplorationWorld(random_map(11, size=size), WorldConfig(n_robots=n, sensor_range_m=lidar,
                                                                    max_time_s=60.0))
    m = run_episode(world, method, seed=0)
    assert m.completed or m.truncated
    assert m.decisions > 0


def test_a_policy_checkpoint_refuses_a_map_too_small():
    method = PolicyMethod()
    with pytest.raises(ValueError, match="at least 16 x 16"):
        method.check_task(2, (12, 12))


def test_a_checkpoint_of_another_model_is_refused(tmp_path):
    from tbde.methods.tbde_net import SHIPPED_CHECKPOINT
    from tbde.networks.checkpoint_file import CheckpointError, load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(SHIPPED_CHECKPOINT)
    ckpt["model"] = {**ckpt["model"], "d_model": 32}  # weights of a 64-wide model under a 32-wide config
    save_checkpoint(tmp_path / "other.pt", {k: v for k, v in ckpt.items() if k != "format"})
    with pytest.raises(CheckpointError, match="do not fit"):
        PolicyMethod(checkpoint=str(tmp_path / "other.pt"))


@pytest.mark.slow
def test_actor_warmup_updates_leave_the_actor_alone(tmp_path, tiny_cfg):
    """With trainer.actor_warmup_updates above the run's updates only the critic learns."""
    from tbde.training.trainer import Trainer

    out = tmp_path / "run"
    out.mkdir()
    trainer = Trainer(tiny_cfg(out, "model=tbde_candidates", "trainer.episodes=3", "eval.every_episodes=0",
                               "trainer.actor_warmup_updates=1000"), out)
    actor0 = {k: v.clone() for k, v in trainer.learner.loss.actor_network_params.items(True, True)}
    critic0 = {k: v.clone() for k, v in trainer.learner.loss.value_network_params.items(True, True)}
    summary = trainer.run()
    trainer.log.close()
    assert summary["updates"] > 0
    loss = trainer.learner.loss
    assert all(torch.equal(v, actor0[k]) for k, v in loss.actor_network_params.items(True, True))
    assert any(not torch.equal(v, critic0[k]) for k, v in loss.value_network_params.items(True, True))
