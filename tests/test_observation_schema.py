"""The one observation schema (tbde/envs/schema.py): its bounds hold on real episodes in all three envs,
actors read only actor entries, a model's declared options cover what its actor reads, no env file
spells an entry's name, and the world and the planner's snapshot answer the same read-side Protocol."""

from __future__ import annotations

import ast
import dataclasses
import pathlib

import numpy as np
import pytest

from tbde.envs import keys as K
from tbde.envs.gym_env import MultiRobotExplorationEnv
from tbde.envs.observation import observe
from tbde.envs.pettingzoo_env import MultiRobotExplorationParallelEnv
from tbde.envs.random_policy import MaskedRandomPolicy
from tbde.envs.schema import BY_KEY, SCHEMA, EnvOptions, entries
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.planner.snapshot import DecisionSnapshot
from tbde.world import ExplorationWorld, WorldConfig, random_map
from tbde.world.queries import DecisionQueries, WorldQueries

ENVS = pathlib.Path(__file__).resolve().parents[1] / "tbde" / "envs"
SIZE = 48
ALL = {"distances": True, "candidates": 8, "sectors": 8}


def world_cfg(n: int, comm: float = 2.0) -> WorldConfig:
    # a short comm range: teammates drop in and out of contact (stale cells, goals and ages)
    return WorldConfig(n_robots=n, sensor_range_m=1.5, comm_range_m=comm)


# ------------------------------------------------------------------------------------ the schema itself
def test_every_entry_is_described_once_with_a_reader_and_a_group():
    assert len({e.key for e in SCHEMA}) == len({e.name for e in SCHEMA}) == len(SCHEMA)
    constants = set()
    for v in vars(K).values():  # the key constants and the tuples of them (METRIC_FLOAT_KEYS, ...)
        if isinstance(v, tuple) and v:
            constants |= {v} if isinstance(v[0], str) else {k for k in v if isinstance(k, tuple)}
    for e in SCHEMA:
        assert e.key in constants or e.key == (K.ELAPSED_S,), f"{e.key} is not a key of tbde/envs/keys.py"
        assert e.dtype in (np.uint8, np.int64, np.float32, np.bool_)
    # the server's view and the true metrics are critic-only; what a robot knows is the actor's
    assert {e.reader for e in SCHEMA if e.key[0] in (K.STATE, K.METRICS, K.REWARD_TERMS)} == {"critic"}
    assert {e.reader for e in SCHEMA if e.key[0] == K.AGENTS} == {"actor"}
    assert BY_KEY[K.METRIC_COVERAGE].reader == "critic"


def test_env_options_are_checked_once_for_every_env():
    assert EnvOptions(**ALL).groups == ("base", "distances", "candidates", "sectors")
    assert EnvOptions().groups == ("base",)
    for bad in ({"candidates": 2000}, {"candidates": True}, {"sectors": 65}, {"sectors": -1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            EnvOptions(**bad)
    with pytest.raises(ValueError, match="candidates must be an integer in 0..1024"):
        ExplorationEnv(random_map(1, size=SIZE), world_cfg(2), candidates=2000)
    with pytest.raises(ValueError, match="sectors must be an integer in 0..64"):
        MultiRobotExplorationEnv(config=world_cfg(2), map_seed=1, map_size=SIZE, sectors=100)


# ---------------------------------------------------------------------------- true bounds, real episodes
def check_spec(env: ExplorationEnv, td) -> None:
    spec = env.full_observation_spec
    for key in spec.keys(True, True):
        assert spec[key].is_in(td[key]), f"{key} = {td[key]} is outside its spec {spec[key]}"


@pytest.mark.parametrize("n, turns", [(2, True), (3, False)])
def test_torchrl_observations_lie_in_their_specs(n, turns):
    env = ExplorationEnv([random_map(s, size=SIZE) for s in (1, 2)], world_cfg(n), seed=0, turns=turns, **ALL)
    policy = MaskedRandomPolicy(seed=n)
    td, episodes, steps = env.reset(), 0, 0
    while episodes < 2:
        check_spec(env, td)
        td = env.step(policy(td))["next"]
        steps += 1
        if td[K.DONE].item():
            check_spec(env, td)  # the final metrics too
            episodes += 1
            td = env.reset()
        assert steps < 2000
    assert steps > 20


def test_gymnasium_observations_lie_in_their_space():
    env = MultiRobotExplorationEnv(config=world_cfg(3), map_size=SIZE, invalid_action="nearest", **ALL)
    assert {"candidate_features", "candidate_cells", "candidate_mask", "sector_cells", "sector_mask"} <= set(
        env.observation_space.spaces)
    rng = np.random.default_rng(0)
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            assert env.observation_space.contains(obs), [k for k, s in env.observation_space.items()
                                                         if not s.contains(obs[k])]
            action = [rng.choice(np.flatnonzero(row)) for row in obs[K.ACTION_MASK[-1]]]
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        assert env.observation_space.contains(obs)


def test_pettingzoo_observations_and_state_lie_in_their_spaces():
    env = MultiRobotExplorationParallelEnv(config=world_cfg(3), map_size=SIZE, **ALL)
    actor_names = {e.name for e in entries(EnvOptions(**ALL).groups, readers=("actor",))}
    rng = np.random.default_rng(0)
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        while True:
            for agent, o in obs.items():
                assert set(o) == actor_names  # what the robot knows, nothing critic-only
                space = env.observation_space(agent)
                assert space.contains(o), [k for k in o if not space[k].contains(o[k])]
            assert env.state_space.contains(env.state())
            if not env.agents:
                break
            actions = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in env.agents}
            obs, *_ = env.step(actions)


# ---------------------------------------------------------------------------------- models and readers
SMALL = {"d_model": 16, "n_layers": 1, "n_heads": 2, "mlp_hidden": [16], "turns": True}
MAP_NET = {**SMALL, "lstm_hidden": 16, "critic": {"mlp_hidden": [16], "head_hidden": [8]}}
CNN = {"encoder": "cnn", "cnn": {"channels": [4, 8], "pooled": 2}}
PIXEL_HEAD = {"head": {"seed_shape": [2, 8, 8], "deconv_channels": [4]}}
MODELS = {  # the shipped model families at the smoke preset's sizes (plain mappings, as in a checkpoint)
    "tbde": {**MAP_NET, **PIXEL_HEAD, "action_head": "map"},
    "tbde-distances": {**MAP_NET, **PIXEL_HEAD, "action_head": "map", "distances": True},
    "cnn": {**MAP_NET, **PIXEL_HEAD, **CNN, "action_head": "map"},
    "dme_drl": {**MAP_NET, **CNN, "action_head": "directions", "sectors": 8, "share_params": True},
    "dme_drl-distances": {**MAP_NET, **CNN, "action_head": "directions", "sectors": 6, "share_params": True,
                          "distances": True},
    "tbde_candidates": {**SMALL, "action_head": "candidates", "candidates": 8, "share_params": True,
                        "memory": "none", "grid": 4},
}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_actors_read_only_actor_entries_their_model_declared(name):
    from tbde.networks.factory import build_actor_critic, declared_env_options, env_options
    from tbde.networks.policy import policy_sectors, uses_distances

    model = MODELS[name]
    actor, critic = build_actor_critic(model, (40, 40), 2)
    options = env_options(model)
    assert declared_env_options(actor) == options and options.turns
    assert options.distances == uses_distances(actor) and options.sectors == policy_sectors(actor)
    assert options.candidates == model.get("candidates", 0) * (model["action_head"] == "candidates")
    read = [key for key in actor.in_keys if key in BY_KEY]
    assert read, actor.in_keys
    for key in read:
        assert BY_KEY[key].reader == "actor", f"the {name} actor reads the critic-only entry {key}"
        assert BY_KEY[key].group in options.groups, f"the {name} actor reads {key}, which it did not declare"
    assert any(BY_KEY[k].reader == "critic" for k in critic.in_keys if k in BY_KEY)  # the critic's state
    # the env built from the declaration feeds the actor
    env = ExplorationEnv(random_map(1, size=40), world_cfg(2), seed=0, **dataclasses.asdict(options))
    td = env.reset()
    assert all(key in td.keys(True, True) for key in read)


def test_an_actor_without_a_declaration_is_refused_naming_the_fix():
    from tbde.methods import PolicyMethod
    from tbde.networks.candidate_ranker import make_candidate_actor_critic

    actor, _ = make_candidate_actor_critic(d_model=16, n_heads=2, n_layers=1, grid=4, hidden=16)
    with pytest.raises(ValueError, match="build_actor_critic, or pass options=EnvOptions"):
        PolicyMethod.from_policy(actor, 2, (40, 40))
    method = PolicyMethod.from_policy(actor, 2, (40, 40), options=EnvOptions(candidates=8, turns=True))
    assert method.candidates == 8 and method.turns


# ------------------------------------------------------------------------------------ names and queries
def test_no_env_file_spells_an_entry_name():
    """Entry names live in tbde/envs/keys.py; the env files use its constants and the schema."""
    names = {e.name for e in SCHEMA}
    for path in sorted(ENVS.glob("*.py")):
        if path.name == "keys.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and node.value in names:
                pytest.fail(f"tbde/envs/{path.name}:{node.lineno} spells {node.value!r}")


def snapshot_of(world: ExplorationWorld) -> DecisionSnapshot:
    """A DecisionSnapshot of the world's current decision, from its public queries only."""
    heard = [world.teammates(i) for i in range(world.n)]
    maps = np.stack([world.local_map(i) for i in range(world.n)])
    targets = {i: world.targets(i) for i in world.asking}
    return DecisionSnapshot(maps, world.cells(), np.stack([h["cell"] for h in heard]),
                            np.stack([h["goal"] for h in heard]), np.stack([h["age_s"] for h in heard]),
                            targets, world.goals(), world.decision_age_s(), world.config, world.resolution,
                            world.time_s, world.remaining_path())


def test_the_world_and_the_planner_snapshot_answer_one_protocol():
    world = ExplorationWorld(random_map(3, size=SIZE), world_cfg(3))
    world.reset(seed=1)
    for _ in range(6):
        world.step({i: int(world.targets(i).cells[0]) for i in world.asking})
    snap = snapshot_of(world)
    assert isinstance(world, DecisionQueries) and isinstance(snap, DecisionQueries)
    assert not any(v is getattr(WorldQueries, k, None) for k, v in vars(DecisionSnapshot).items())
    for i in world.asking:
        a, b = world.view(i), snap.view(i)
        for field in dataclasses.fields(a):
            x, y = getattr(a, field.name), getattr(b, field.name)
            assert x is y or (np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y), field.name
    ours, theirs = observe(world, **ALL), observe(snap, **ALL)
    for e in entries(EnvOptions(**ALL).groups, readers=("actor",)):  # all a robot knows is the same
        np.testing.assert_array_equal(ours[e.name], theirs[e.name], err_msg=e.name)
    assert snap.local_map(0).flags.writeable is False
    with pytest.raises(ValueError):
        snap.local_map(0)[0, 0] = 0
