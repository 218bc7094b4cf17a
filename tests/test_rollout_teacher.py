"""The warm start's look-ahead teacher and the world copy it rolls out on."""

import numpy as np
import pytest
import torch

from tbde.envs.keys import CANDIDATE_ACTION_MASK
from tbde.methods.episode import run_episode
from tbde.methods.next_best_view import NextBestView
from tbde.networks.candidate_ranker import make_candidate_actor_critic
from tbde.training.config import WarmStartConfig
from tbde.training.rollout_teacher import RolloutTeacher
from tbde.training.warm_start import DAggerWarmStart
from tbde.world import ExplorationWorld, WorldConfig, random_map

CONFIG = WorldConfig(n_robots=2, sensor_range_m=3.0, comm_range_m=3.0)


def _finish(world, method):
    while not world.done:
        world.step(method.goals(world))
    return world.metrics()


def test_a_clone_goes_on_as_the_world_would_and_leaves_it_alone():
    grid = random_map(5, size=64)
    reference = run_episode(ExplorationWorld(grid, CONFIG), NextBestView(), seed=1)
    world = ExplorationWorld(grid, CONFIG)
    world.reset(seed=1)
    nbv = NextBestView()
    for _ in range(3):
        world.step(nbv.goals(world))
    twin = world.clone()
    copied = _finish(twin, NextBestView())  # runs first: the original must not see any of it
    original = _finish(world, nbv)
    assert copied.time_s == original.time_s == reference.time_s
    assert copied.decisions == original.decisions == reference.decisions
    assert copied.coverage == original.coverage == reference.coverage
    assert not np.shares_memory(twin._maps, world._maps)
    # the copy's frontier index follows the copy's maps, not the original's
    assert all(np.shares_memory(i.known, twin._maps) or np.shares_memory(i.known, twin._global)
               for i in twin._index.index)


def test_rolling_out_only_the_base_choice_is_the_base_method():
    grid = random_map(7, size=64)
    base = run_episode(ExplorationWorld(grid, CONFIG), NextBestView(), seed=2)
    teacher = RolloutTeacher(NextBestView(), width=1)
    same = run_episode(ExplorationWorld(grid, CONFIG), teacher, seed=2)
    assert (same.time_s, same.decisions) == (base.time_s, base.decisions)
    assert teacher.rollouts == base.decisions  # one rollout per decision


def test_looking_ahead_beats_the_base_method():
    base, ahead = [], []
    for m in range(6):
        grid = random_map(100 + m, size=64)
        base.append(run_episode(ExplorationWorld(grid, CONFIG), NextBestView(), seed=m).time_s)
        ahead.append(run_episode(ExplorationWorld(grid, CONFIG), RolloutTeacher(NextBestView(), 4),
                                 seed=m).time_s)
    assert sum(ahead) < 0.95 * sum(base), (ahead, base)


def test_bad_widths_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="width"):
        RolloutTeacher(NextBestView(), 0)
    with pytest.raises(ValueError, match="margin"):
        RolloutTeacher(NextBestView(), 2, margin=1.0)
    with pytest.raises(ValueError, match="trainer.warm_start.rollouts"):
        WarmStartConfig(rollouts=-1)
    with pytest.raises(ValueError, match="trainer.warm_start.rollout_margin"):
        WarmStartConfig(rollouts=2, rollout_margin=-0.1)


def test_a_margin_keeps_the_base_choice_unless_another_is_clearly_faster():
    grid = random_map(7, size=64)
    base = run_episode(ExplorationWorld(grid, CONFIG), NextBestView(), seed=2)
    almost = run_episode(ExplorationWorld(grid, CONFIG), RolloutTeacher(NextBestView(), 4, margin=0.999),
                         seed=2)
    assert (almost.time_s, almost.decisions) == (base.time_s, base.decisions)


@pytest.mark.parametrize("rollouts", [0, 3])
def test_the_warm_start_labels_with_the_look_ahead_teacher(rollouts):
    torch.manual_seed(0)
    actor, _ = make_candidate_actor_critic(d_model=16, n_heads=2, n_layers=1, grid=4, hidden=16)
    grid = random_map(5, size=64)
    dagger = DAggerWarmStart([grid], CONFIG, "next_best_view", candidates=8, episodes=1, beta_episodes=1,
                             updates_per_episode=0, batch_size=8, capacity=4000, seed=0,
                             mask_key=CANDIDATE_ACTION_MASK, rollouts=rollouts)
    dagger.run(actor, torch.optim.Adam(actor.parameters()))  # episode 0: the teacher drives
    labels = [int(lab.max()) for _, lab in dagger.data[2]]
    teacher = RolloutTeacher(NextBestView(), rollouts) if rollouts else NextBestView()
    goals = []
    run_episode(ExplorationWorld(grid, CONFIG), teacher, seed=0,
                on_step=lambda w, g: goals.extend(g.values()) if g else None)
    plain = []
    run_episode(ExplorationWorld(grid, CONFIG), NextBestView(), seed=0,
                on_step=lambda w, g: plain.extend(g.values()) if g else None)
    assert labels == goals
    assert (labels != plain) == bool(rollouts)  # the look-ahead changes the labels on this map
