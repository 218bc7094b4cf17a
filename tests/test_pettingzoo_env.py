"""The PettingZoo ParallelEnv (MultiRobotExplorationParallelEnv), alone and under TorchRL's wrapper."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from pettingzoo.test.state_test import test_parallel_env as pettingzoo_state_test

from tbde.envs.keys import REWARD_TERM_NAMES
from tbde.envs.observation import observe
from tbde.envs.pettingzoo_env import MultiRobotExplorationParallelEnv
from tbde.envs.schema import entries
from tbde.world import WorldConfig

SIZE = 40  # the tiny maps of conftest.py
KW = {"map_size": SIZE, "sensor_range_m": 1.5}


def make_env(n=2, comm=5.0, map_seed=0, **kw):
    return MultiRobotExplorationParallelEnv(map_seed=map_seed, n_robots=n, comm_range_m=comm, **KW, **kw)


def random_actions(env, obs, rng, only_acting=False):
    """One valid cell per live agent (only the acting ones with ``only_acting``), drawn with ``rng``."""
    return {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents
            if not only_acting or obs[a]["acting"][0]}


def run_episode(env, seed, action_seed=0, max_steps=500):
    """(observations, rewards) of every step of a seeded episode with seeded random valid actions."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    trace = [(obs, None)]
    for _ in range(max_steps):
        if not env.agents:
            break
        obs, rewards, *_ = env.step(random_actions(env, obs, rng))
        trace.append((obs, rewards))
    return trace


def same_trace(a, b) -> bool:
    if len(a) != len(b):
        return False
    for (obs_a, rew_a), (obs_b, rew_b) in zip(a, b, strict=True):
        if rew_a != rew_b or obs_a.keys() != obs_b.keys():
            return False
        for agent in obs_a:
            if any(not np.array_equal(obs_a[agent][k], obs_b[agent][k]) for k in obs_a[agent]):
                return False
    return True


def step_until(env, obs, rng, cond, max_steps=200):
    """Step with random valid actions until ``cond(env)``; returns the last observations."""
    for _ in range(max_steps):
        if cond(env):
            return obs
        obs, *_ = env.step(random_actions(env, obs, rng))
        assert env.agents, "the episode ended before the condition held"
    raise AssertionError("condition never held")


# --------------------------------------------------------------------------------------------- API
@pytest.mark.parametrize("n,distances", [(2, False), (3, True)])
def test_parallel_api_test_passes(n, distances):
    env = make_env(n, distances=distances)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # the api test reports most problems as warnings
        parallel_api_test(env, num_cycles=300)
        pettingzoo_state_test(env)  # state_space is a Space and holds state()
    assert env.possible_agents == [f"robot_{i}" for i in range(n)]
    assert env.metadata["name"] == "tbde_multi_robot_exploration_v0"
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.action_space(agent).n == SIZE * SIZE
    assert env.observation_space("robot_0") is not env.observation_space("robot_1")  # seeded separately


def test_constructor_rejects_bad_input_naming_it(tiny_map):
    with pytest.raises(TypeError, match="n_robot"):
        MultiRobotExplorationParallelEnv(map_seed=0, n_robot=2, **KW)
    with pytest.raises(ValueError, match="invalid_action"):
        make_env(invalid_action="skip")
    with pytest.raises(ValueError, match="n_robots"):
        make_env(n=0)
    with pytest.raises(ValueError, match="at most one of"):
        MultiRobotExplorationParallelEnv(tiny_map(0), map_seed=0)
    env = MultiRobotExplorationParallelEnv(tiny_map(0), WorldConfig(n_robots=3), sensor_range_m=1.5)
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"] and env.config.sensor_range_m == 1.5
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    with pytest.raises(RuntimeError, match="reset"):
        env.state()


# ------------------------------------------------------------------------------------ observations
@pytest.mark.parametrize("distances", [False, True])
def test_each_robot_sees_only_its_own_knowledge(distances):
    n = 3
    env = make_env(n, comm=0.0, distances=distances)  # out of contact: teammates only as last heard
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    own = {"local_map", "cell", "teammate_cell", "teammate_goal", "teammate_age", "decision_age",
           "action_mask", "acting"} | ({"target_distance"} if distances else set())
    state_names = {e.name for e in entries(readers=("critic",))}
    stale = 0
    while True:
        world = env.world
        arrays = observe(world, distances)
        cells = world.cells()
        for i, agent in enumerate(env.possible_agents):
            o = obs[agent]
            assert set(o) == own and not set(o) & state_names  # no global map, no true cells
            assert env.observation_space(agent).contains(o)
            for k in own - {"action_mask"}:
                np.testing.assert_array_equal(o[k], arrays[k][i])
            np.testing.assert_array_equal(o["action_mask"].astype(bool), arrays["action_mask"][i])
            assert o["acting"].shape == (1,) and infos[agent]["acting"] == bool(o["acting"][0])
            heard = world.teammates(i)
            np.testing.assert_array_equal(o["teammate_cell"], heard["cell"])
            np.testing.assert_array_equal(o["teammate_goal"], heard["goal"])
            np.testing.assert_array_equal(o["cell"], cells[i])
            stale += int(sum((o["teammate_cell"][j] != cells[j]).any() for j in range(n) if j != i))
        state = env.state()
        assert env.state_space.contains(state)
        for k in state:
            np.testing.assert_array_equal(state[k], arrays[k])
        if not env.agents:
            break
        obs, _, _, _, infos = env.step(random_actions(env, obs, rng))
    assert stale > 0  # some teammate was seen where it was last heard of, not where it is


# ------------------------------------------------------------------------------------------ seeding
def test_seeded_reset_reproduces_episodes():
    env = make_env(2, map_seed=None)  # a new random map every episode, drawn from the seed
    first = run_episode(env, seed=5)
    assert len(first) > 2
    assert same_trace(first, run_episode(env, seed=5))  # the same env, reset with the seed again
    assert same_trace(first, run_episode(make_env(2, map_seed=None), seed=5))  # a fresh env
    assert not same_trace(first, run_episode(env, seed=6))
    fixed = make_env(2)  # one map: the seed still draws the starts
    assert not same_trace(run_episode(fixed, seed=1), run_episode(fixed, seed=2))
    # PettingZoo's own check (unmasked random actions, so "nearest" makes them valid)
    parallel_seed_test(lambda: make_env(2, map_seed=None, invalid_action="nearest"), num_cycles=100)


# ------------------------------------------------------------------------------------------ actions
def test_action_checks_name_the_agent():
    env = make_env(2)
    obs, _ = env.reset(seed=0)
    acting = [a for a in env.agents if obs[a]["acting"][0]]
    assert acting
    agent = acting[-1]
    bad = int(np.flatnonzero(obs[agent]["action_mask"] == 0)[0])
    actions = random_actions(env, obs, np.random.default_rng(0))
    with pytest.raises(ValueError, match=agent):
        env.step({**actions, agent: bad})
    with pytest.raises(ValueError, match=agent):
        env.step({**actions, agent: SIZE * SIZE})  # not a cell index
    with pytest.raises(ValueError, match=agent):
        env.step({a: v for a, v in actions.items() if a != agent})  # missing
    with pytest.raises(ValueError, match="robot_7"):
        env.step({**actions, "robot_7": 0})
    obs, *_ = env.step(actions)  # nothing was consumed by the failed calls
    assert env.agents


def test_non_acting_actions_are_ignored_and_nearest_replaces():
    def setup():
        env = make_env(3)
        obs, _ = env.reset(seed=1)
        rng = np.random.default_rng(1)
        obs = step_until(env, obs, rng, lambda e: 0 < len(e.world.asking) < e.core.n)
        return env, obs, rng

    a, obs_a, rng_a = setup()
    b, obs_b, _ = setup()
    idle = [x for x in a.agents if not obs_a[x]["acting"][0]]
    actions = random_actions(a, obs_a, rng_a, only_acting=True)
    out_a = a.step({**actions, **dict.fromkeys(idle, -3)})  # nonsense for idle agents: ignored
    out_b = b.step(actions)  # idle agents absent
    assert out_a[1] == out_b[1] and out_a[2] == out_b[2]
    for agent in a.possible_agents:
        for k in out_a[0][agent]:
            np.testing.assert_array_equal(out_a[0][agent][k], out_b[0][agent][k])

    env = make_env(2, invalid_action="nearest")
    obs, infos = env.reset(seed=0)
    agent = next(x for x in env.agents if obs[x]["acting"][0])
    bad = int(np.flatnonzero(obs[agent]["action_mask"] == 0)[0])
    _, _, _, _, infos = env.step({**random_actions(env, obs, np.random.default_rng(0)), agent: bad})
    assert infos[agent]["replaced"] is True
    assert not any(infos[x]["replaced"] for x in env.possible_agents if x != agent)


# ------------------------------------------------------------------------------------------ episodes
def test_episode_runs_to_done_and_agents_empty():
    env = make_env(3)
    obs, infos = env.reset(seed=3)
    keys = set(infos["robot_0"])
    assert keys >= {"acting", "replaced", "elapsed_s", "coverage", "decisions"}
    assert keys >= {f"reward_{k}" for k in REWARD_TERM_NAMES}
    rng = np.random.default_rng(3)
    total = 0.0
    for _ in range(500):
        live = list(env.agents)
        obs, rewards, terms, truncs, infos = env.step(random_actions(env, obs, rng))
        assert set(obs) == set(rewards) == set(terms) == set(truncs) == set(infos) == set(live)
        assert len(set(rewards.values())) == 1  # the team reward for everyone
        assert all(set(i) == keys for i in infos.values())  # the same keys every step
        info = infos["robot_0"]
        assert rewards["robot_0"] == pytest.approx(sum(info[f"reward_{k}"] for k in REWARD_TERM_NAMES))
        total += rewards["robot_0"]
        if not env.agents:
            break
    assert env.agents == []
    assert all(terms.values()) or all(truncs.values())
    final = env.world.metrics()
    assert info["coverage"] == pytest.approx(final.coverage) and info["decisions"] == final.decisions
    assert info["overlap"] == pytest.approx(final.overlap) and info["time_s"] == pytest.approx(final.time_s)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    obs, _ = env.reset()
    assert env.agents == env.possible_agents


# ------------------------------------------------------------------------------------------ TorchRL
@pytest.mark.slow
def test_torchrl_pettingzoo_wrapper_rollout():
    import torch
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    n = 3
    env = make_env(n, distances=True)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        wrapped = PettingZooWrapper(env, return_state=True, seed=0)
    assert wrapped.group_map == {"robot": env.possible_agents}
    check_env_specs(wrapped, seed=0)
    td = wrapped.rollout(5)
    assert td.batch_size == (5,)
    assert td["robot", "observation", "local_map"].shape == (5, n, SIZE, SIZE)
    assert td["robot", "observation", "acting"].shape == (5, n, 1)
    assert td["robot", "action_mask"].shape == (5, n, SIZE * SIZE)
    assert "global_map" not in td["robot", "observation"].keys()
    assert td["state", "global_map"].shape == (5, SIZE, SIZE)
    assert td["next", "robot", "reward"].shape == (5, n, 1)
    # the wrapper's random actions obey the masks it got from the env (else "raise" would have fired)
    acting = td["robot", "observation", "acting"][..., 0]
    chosen = td["robot", "action_mask"].gather(-1, td["robot", "action"].unsqueeze(-1))[..., 0]
    assert torch.all(chosen[acting])
    full = wrapped.rollout(500)  # to the end of the episode: all agents are done at once
    assert full["next", "done"][-1].item() and full["next", "robot", "done"][-1].all()
    assert env.agents == []
