"""The TorchRL env (ExplorationEnv) and the Gymnasium env (MultiRobotExplorationEnv)."""

from __future__ import annotations

import contextlib
import functools
import math

import cv2
import gymnasium
import numpy as np
import pytest
import torch
import torch.multiprocessing as mp
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import ActionMask, GymEnv, ParallelEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

import tbde.envs  # noqa: F401  (registers the Gymnasium id)
from tbde.envs.gym_env import ENV_ID, MultiRobotExplorationEnv
from tbde.envs.keys import ACTING as ACTING_KEY
from tbde.envs.keys import ACTION as ACTION_KEY
from tbde.envs.keys import ACTION_MASK as MASK_KEY
from tbde.envs.keys import REWARD as REWARD_KEY
from tbde.envs.keys import REWARD_TERM_NAMES as REWARD_TERMS
from tbde.envs.observation import AGE_CAP_S
from tbde.envs.random_policy import MaskedRandomPolicy, masked_action_ok
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.world import WorldConfig, random_map
from tbde.world.cells import FREE
from tbde.world.frontiers import frontier_mask

SIZE = 80


@functools.cache
def small_map(seed: int = 1, size: int = SIZE):
    return random_map(seed, size=size)


def cfg(n=2, comm=5.0, sensor=4.0, **kw):
    return WorldConfig(n_robots=n, comm_range_m=comm, sensor_range_m=sensor, **kw)


def make_env(seed=0, n=2, comm=5.0):
    return ExplorationEnv(small_map(), cfg(n, comm), seed=seed)


# ------------------------------------------------------------------------------------------- specs
@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("comm", [5.0, math.inf])
def test_check_env_specs(n, comm):
    env = make_env(0, n, comm)
    check_env_specs(env, seed=0)
    spec = env.full_action_spec[ACTION_KEY]
    assert spec.shape == (n,) and spec.n == SIZE * SIZE
    assert env.full_observation_spec[MASK_KEY].shape == (n, SIZE * SIZE)
    assert env.full_observation_spec["agents"].shape == (n,)
    assert env.full_reward_spec[REWARD_KEY].shape == (n, 1)
    for key in ("done", "terminated", "truncated"):  # at the root, as in VMAS
        assert env.full_done_spec[key].shape == (1,) and env.full_done_spec[key].dtype == torch.bool


def test_maps_of_different_shapes_are_rejected():
    with pytest.raises(ValueError, match=r"\(80, 80\).*\(64, 64\)"):
        ExplorationEnv([small_map(1), small_map(2, 64)], cfg())
    grids = {0: small_map(1), 1: small_map(2, 64)}
    env = ExplorationEnv(lambda s: grids[min(s, 1)], cfg(), seed=0)  # maps(0) fixes the shape
    with pytest.raises(ValueError, match=r"shape \(64, 64\)"):
        env.reset()


# --------------------------------------------------------------------------------------- rollouts
def frontier_neighbourhood(local_map: np.ndarray) -> np.ndarray:
    """bool: cells on or 8-next to a robust frontier cell."""
    return cv2.dilate(frontier_mask(local_map, "robust"), np.ones((3, 3), np.uint8)).astype(bool)


def check_state(env: ExplorationEnv, td) -> None:
    world = env.world
    mask = td[MASK_KEY].numpy()
    acting = td[ACTING_KEY].numpy()[:, 0]
    local = td["agents", "observation", "local_map"].numpy()
    cells = td["agents", "observation", "cell"].numpy()
    assert sorted(np.flatnonzero(acting).tolist()) == sorted(world.asking)
    for i in range(env.n_agents):
        if acting[i]:
            assert np.array_equal(np.flatnonzero(mask[i]), np.sort(world.targets(i).cells))
            hit = np.flatnonzero(mask[i])
            assert np.all(local[i].flat[hit] == FREE)
            assert np.all(frontier_neighbourhood(local[i]).flat[hit])
        else:  # the placeholder: a single True at the robot's own cell
            assert np.flatnonzero(mask[i]).tolist() == [cells[i, 0] * SIZE + cells[i, 1]]
    assert torch.equal(env.full_action_spec[ACTION_KEY].mask, td[MASK_KEY])
    np.testing.assert_array_equal(local, np.stack([world.local_map(i) for i in range(env.n_agents)]))
    np.testing.assert_array_equal(td["state", "global_map"].numpy(), world.global_map)
    np.testing.assert_array_equal(td["state", "goals"].numpy(), world.goals())


@pytest.mark.parametrize("policy", ["rand_action", "masked"])
def test_rollout_to_done_with_valid_masks(policy):
    torch.manual_seed(0)
    env = make_env(0, n=3)
    pick = env.rand_action if policy == "rand_action" else MaskedRandomPolicy(seed=0)
    td = env.reset()
    steps, saw_idle = 0, False
    while True:
        check_state(env, td)
        saw_idle |= not bool(td[ACTING_KEY].all())
        td = pick(td)
        ok = masked_action_ok(td[MASK_KEY], td[ACTION_KEY])
        assert ok[td[ACTING_KEY][:, 0]].all()
        td = env.step(td)
        nxt = td["next"]
        assert nxt[REWARD_KEY].shape == (3, 1) and nxt[REWARD_KEY].dtype == torch.float32
        assert torch.all(nxt[REWARD_KEY] == nxt[REWARD_KEY][0])  # the team reward, per agent
        terms = sum(float(nxt["reward_terms", k]) for k in REWARD_TERMS)
        assert float(nxt[REWARD_KEY][0]) == pytest.approx(terms, abs=1e-3)
        steps += 1
        if nxt["done"].item():
            break
        td = step_mdp(td)
        assert steps < 500
    assert saw_idle, "some state should have a non-acting robot (3 robots, event-driven steps)"
    assert not nxt[ACTING_KEY].any()
    m = env.world.metrics()  # kept after the done, and written in the final step
    assert nxt["metrics", "coverage"].item() == pytest.approx(m.coverage, rel=1e-6)
    assert nxt["metrics", "time_s"].item() == pytest.approx(m.time_s, rel=1e-6)
    assert nxt["metrics", "decisions"].item() == m.decisions
    assert nxt["terminated"].item() == m.completed and nxt["truncated"].item() == m.truncated


def test_teammate_fields_are_finite_and_consistent():
    env = make_env(0, n=3, comm=0.0)  # comm 0: nobody is ever heard, every age is the cap
    td = env.reset()
    age = td["agents", "observation", "teammate_age"]
    assert torch.isfinite(age).all()
    n = 3
    off = ~torch.eye(n, dtype=torch.bool)
    assert torch.all(age[off] == AGE_CAP_S) and torch.all(age.diagonal() == 0)
    assert torch.all(td["agents", "observation", "teammate_cell"][off] == -1)
    assert torch.equal(td["agents", "observation", "teammate_cell"].diagonal().T,
                       td["agents", "observation", "cell"])


def test_invalid_action_of_an_acting_agent_raises_and_idle_actions_are_ignored():
    env = make_env(0, n=3)
    td = env.reset()
    acting = td[ACTING_KEY][:, 0]
    i = int(torch.nonzero(acting).flatten()[0])
    bad = MaskedRandomPolicy(seed=0)(td.clone())
    bad[ACTION_KEY][i] = 0  # the perimeter wall: never a target
    with pytest.raises(ValueError, match=rf"agent {i} .*cell 0 = \(row, col\) \(0, 0\)"):
        env.step(bad)
    # Run until some robot is not acting, then give it a nonsense action: it is ignored.
    policy = MaskedRandomPolicy(seed=1)
    for _ in range(200):
        if not td[ACTING_KEY].all():
            break
        td = step_mdp(env.step(policy(td)))
        assert not td["done"].item()
    idle = torch.nonzero(~td[ACTING_KEY][:, 0]).flatten()
    assert idle.numel()
    td = policy(td)
    td[ACTION_KEY][idle] = 0
    env.step(td)


# ---------------------------------------------------------------------------------------- seeding
def rollout(env, seed, steps=12):
    env.set_seed(seed)
    return env.rollout(steps, policy=MaskedRandomPolicy(seed=seed), break_when_any_done=False)


def test_seeded_rollouts_reproduce_exactly():
    maps = [small_map(1), small_map(2), small_map(3)]
    env = ExplorationEnv(maps, cfg(), seed=123)
    a = rollout(env, 7, 40)  # 40 steps: crosses at least one done and an auto-reset
    b = rollout(ExplorationEnv(maps, cfg(), seed=999), 7, 40)
    c = rollout(env, 8, 40)
    assert a["next", "done"].any()
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):  # overlap is NaN until a done: compare NaN as equal
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True)
    assert not (a == c).all()
    # Torch's global generator drives env.rand_action: seed it too.
    torch.manual_seed(0)
    env.set_seed(3)
    d = env.rollout(15, break_when_any_done=False)
    torch.manual_seed(0)
    env.set_seed(3)
    e = env.rollout(15, break_when_any_done=False)
    for key in d.keys(True, True):
        torch.testing.assert_close(d[key], e[key], rtol=0, atol=0, equal_nan=True)


def test_each_reset_draws_a_map_from_the_list_with_the_seeded_generator():
    maps = [small_map(s) for s in (1, 2, 3)]
    env = ExplorationEnv(maps, cfg(), seed=0)

    def names(seed):
        env.set_seed(seed)
        out = []
        for _ in range(8):
            env.reset()
            out.append((env.world.grid.name, tuple(env.world.cells().ravel())))
        return out

    first = names(5)
    assert first == names(5)
    assert len({name for name, _ in first}) > 1
    assert first != names(6)
    factory_env = ExplorationEnv(functools.partial(random_map, size=SIZE), cfg(), seed=0)
    factory_env.set_seed(1)
    seen = set()
    for _ in range(3):
        factory_env.reset()
        seen.add(factory_env.world.grid.name)
    assert len(seen) == 3  # a fresh map each episode


# ------------------------------------------------------------------------------------------- size
@pytest.mark.slow
def test_observations_are_compact(capsys):
    env = ExplorationEnv(random_map(0), WorldConfig(n_robots=2), seed=0)  # the paper's 222 x 222
    td = env.reset()
    assert td["agents", "observation", "local_map"].dtype == torch.uint8
    assert td["state", "global_map"].dtype == torch.uint8
    assert td[MASK_KEY].dtype == torch.bool and td[ACTING_KEY].dtype == torch.bool
    obs_bytes = td.bytes()
    step = env.step(MaskedRandomPolicy(seed=0)(td.clone()))  # root + action + "next"
    step_bytes = step.bytes()
    h, w = env.map_shape
    n = 2
    # Per observation: n local maps + n masks + the global map, one byte a cell, plus < 4 KB.
    bound = (2 * n + 1) * h * w + 4096
    with capsys.disabled():
        print(f"\n[222x222, 2 robots] observation {obs_bytes} B, transition (obs + next) {step_bytes} B; "
              f"10,000 transitions = {10_000 * step_bytes / 2**30:.2f} GiB, "
              f"10,000 observations = {10_000 * obs_bytes / 2**30:.2f} GiB")
    assert obs_bytes < bound
    assert step_bytes < 2 * bound


# ----------------------------------------------------------------------------- batched, collectors
@pytest.mark.slow
def test_parallel_env():
    make = functools.partial(ExplorationEnv, small_map(), cfg(), 0)
    penv = ParallelEnv(2, make, mp_start_method="fork")
    try:
        penv.set_seed(0)
        r = penv.rollout(10, policy=MaskedRandomPolicy(seed=0), break_when_any_done=False)
        assert r.batch_size == (2, 10)
        assert r["next", "agents", "reward"].shape == (2, 10, 2, 1)
        ok = masked_action_ok(r[MASK_KEY], r[ACTION_KEY])
        assert ok[r[ACTING_KEY][..., 0]].all()
        # The workers' spec masks do not reach the parent; ActionMask keeps its spec in sync.
        tenv = TransformedEnv(penv, ActionMask(ACTION_KEY, MASK_KEY))
        r = tenv.rollout(10, break_when_any_done=False)
        assert masked_action_ok(r[MASK_KEY], r[ACTION_KEY])[r[ACTING_KEY][..., 0]].all()
    finally:
        penv.close()


EXPECTED_BATCH_KEYS = [
    ACTION_KEY, MASK_KEY, ACTING_KEY, ("agents", "observation", "local_map"), ("state", "global_map"),
    ("next", "agents", "reward"), ("next", "done"), ("next", "terminated"), ("next", "truncated"),
    ("next", "reward_terms", "explore"), ("next", "metrics", "coverage"), ("collector", "traj_ids"),
]


def test_collector():
    collector = Collector(make_env(0), MaskedRandomPolicy(seed=0), frames_per_batch=8, total_frames=24,
                          auto_register_policy_transforms=False)  # no InitTracker: not recurrent
    try:
        batches = list(collector)
    finally:
        collector.shutdown()
    assert len(batches) == 3
    keys = set(batches[0].keys(True, True))
    for key in EXPECTED_BATCH_KEYS:
        assert key in keys, key
    for b in batches:
        assert b.batch_size == (8,)
        assert masked_action_ok(b[MASK_KEY], b[ACTION_KEY])[b[ACTING_KEY][..., 0]].all()


@contextlib.contextmanager
def start_method(method: str):
    """Multi-process collectors take the global start method (default spawn: ~17 s here, fork ~1 s)."""
    previous = mp.get_start_method(allow_none=True)
    mp.set_start_method(method, force=True)
    try:
        yield
    finally:
        mp.set_start_method(previous, force=True)


@pytest.mark.slow
def test_multi_sync_collector():
    # policy_factory: under spawn a policy instance without parameters fails to reach the workers
    # (torch cannot share its empty storage); a factory builds one in each worker.
    make = functools.partial(ExplorationEnv, small_map(), cfg(), 0)
    with start_method("fork"):
        collector = MultiSyncCollector([make, make], policy_factory=functools.partial(MaskedRandomPolicy, 0),
                                       frames_per_batch=16, total_frames=32)
        try:
            batches = list(collector)
        finally:
            collector.shutdown()
    assert len(batches) == 2
    keys = set(batches[0].keys(True, True))
    for key in EXPECTED_BATCH_KEYS:
        assert key in keys, key
    assert batches[0].numel() == 16


# -------------------------------------------------------------------------------------- Gymnasium
GYM_KW = dict(map_seed=1, map_size=SIZE, n_robots=2, sensor_range_m=4.0, comm_range_m=5.0)


def masked_sample(rng, mask):
    return np.array([rng.choice(np.flatnonzero(row)) for row in mask])


def test_gymnasium_make_reset_step():
    env = gymnasium.make(ENV_ID, **GYM_KW)
    obs, info = env.reset(seed=0)
    n, hw = 2, SIZE * SIZE
    shapes = {"local_map": (n, SIZE, SIZE), "cell": (n, 2), "teammate_cell": (n, n, 2),
              "teammate_goal": (n, n, 2), "teammate_age": (n, n), "decision_age": (n,),
              "action_mask": (n, hw), "acting": (n,), "global_map": (SIZE, SIZE), "cells": (n, 2),
              "goals": (n, 2)}
    assert {k: v.shape for k, v in obs.items()} == shapes
    assert obs["local_map"].dtype == np.uint8 and obs["action_mask"].dtype == np.bool_
    assert env.observation_space.contains(obs)
    assert env.action_space == gymnasium.spaces.MultiDiscrete([hw] * n)
    rng = np.random.default_rng(0)
    total, done, info = 0.0, False, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(masked_sample(rng, obs["action_mask"]))
        assert set(info["reward_terms"]) == set(REWARD_TERMS)
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        total += reward
        done = terminated or truncated
    assert info["metrics"]["coverage"] == pytest.approx(env.unwrapped.world.metrics().coverage, abs=1e-5)
    assert not obs["acting"].any()
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_robot'"):
        gymnasium.make(ENV_ID, n_robot=2)


def test_gymnasium_seeding_and_invalid_actions():
    env = MultiRobotExplorationEnv(**GYM_KW)

    def run(seed):
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out = [obs]
        for _ in range(6):
            obs, *_ = env.step(masked_sample(rng, obs["action_mask"]))
            out.append(obs)
        return out

    a, b, c = run(4), run(4), run(5)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
    assert not all(np.array_equal(x["cells"], y["cells"]) for x, y in zip(a, c, strict=True))
    obs, _ = env.reset(seed=0)
    i = int(np.flatnonzero(obs["acting"])[0])
    action = masked_sample(np.random.default_rng(0), obs["action_mask"])
    action[i] = 0
    with pytest.raises(ValueError, match=f"agent {i} "):
        env.step(action)
    # "nearest" replaces it by the acting robot's target nearest to the cell asked for.
    near = MultiRobotExplorationEnv(invalid_action="nearest", **GYM_KW)
    near.reset(seed=0)
    _, _, _, _, info = near.step(action)
    assert i in info["replaced"]


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    # The checker steps with unmasked action_space.sample(): the strict env raises on those, so it
    # is checked with invalid_action="nearest" (everything else is the same env).
    check_env(MultiRobotExplorationEnv(invalid_action="nearest", **GYM_KW), skip_render_check=True)



def test_gymnasium_env_emits_path_lengths_on_request():
    from gymnasium.utils.env_checker import check_env

    env = MultiRobotExplorationEnv(distances=True, **GYM_KW)
    assert "target_distance" not in MultiRobotExplorationEnv(**GYM_KW).observation_space.spaces
    obs, _ = env.reset(seed=2)
    assert env.observation_space.contains(obs)
    world = env.world
    for i in world.asking:
        targets = world.targets(i)
        np.testing.assert_allclose(obs["target_distance"][i, targets.cells], targets.distances, rtol=1e-6)
        assert int((obs["target_distance"][i] > 0).sum()) == len(targets)
    assert obs["goal_distance"].shape == (2, 1)
    check_env(MultiRobotExplorationEnv(invalid_action="nearest", distances=True, **GYM_KW),
              skip_render_check=True)


def test_torchrl_gym_env_wrapper():
    env = TransformedEnv(GymEnv(ENV_ID, categorical_action_encoding=True, **GYM_KW), ActionMask())
    check_env_specs(env, seed=0)
    assert env.full_action_spec["action"].shape == (2,)
    torch.manual_seed(0)
    r = env.rollout(200)
    assert r["next", "done"][-1].item()
    assert masked_action_ok(r["action_mask"], r["action"])[r["acting"]].all()


# ------------------------------------------------------------------------------ path-length keys
def test_distances_are_the_planners_path_lengths():
    env = ExplorationEnv(small_map(), cfg(), seed=3, distances=True)
    check_env_specs(env, seed=3)
    assert "target_distance" not in make_env().reset()["agents", "observation"].keys()
    td = env.reset()
    res = env.world.config.dt_s * env.config.speed_mps / small_map().resolution  # cells per tick
    kept = 0
    for _ in range(30):
        world = env.world
        d = td["agents", "observation", "target_distance"]
        for i in range(env.n_agents):
            if i in world.asking:
                targets = world.targets(i)
                assert torch.allclose(d[i, targets.cells].double(), torch.from_numpy(targets.distances))
                assert int((d[i] > 0).sum()) == len(targets)  # 0 off the targets
            else:
                assert (d[i] == 0).all()
        assert (td["state", "goal_distance"][td[ACTING_KEY]] == 0).all()  # an acting robot has no goal yet
        before = td["state", "goal_distance"].clone()
        goals = env.world.goals().copy()
        td = env.step(MaskedRandomPolicy(seed=0)(td))["next"]
        if td["done"]:
            break
        ticks = round(float(td["elapsed_s"]) / env.world.config.dt_s)
        for i in range(env.n_agents):  # a robot that kept its goal got closer by what it travelled
            if not bool(td[ACTING_KEY][i]) and (env.world.goals()[i] == goals[i]).all() and before[i] > 0:
                assert float(td["state", "goal_distance"][i]) == pytest.approx(
                    max(0.0, float(before[i]) - ticks * res), abs=1e-3)
                kept += 1
    assert kept > 0
