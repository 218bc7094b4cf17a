"""Metrics pinned before the package was restructured (issue 10): the same seeds must give the same
episodes, the same env rollout and the same tiny training run. A change here is a behaviour change."""

from __future__ import annotations

import csv

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from tbde.cli.configs import CONFIG_DIR
from tbde.envs.random_policy import MaskedRandomPolicy
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.methods import make_method
from tbde.methods.episode import run_episode
from tbde.training.trainer import train
from tbde.world import ExplorationWorld, WorldConfig, random_map

# method: (time_s, distance_m, decisions) on random_map(7, size=96), 2 robots, 3 m LiDAR, 5 m comm, seed 11
EPISODES = {
    # issue 14: small frontier clusters count before the team stops (it had stopped 0.1 s early, below 99 %)
    "assignment": (8.6, 17.2, 107),
    "coordinated_utility": (8.5, 17.0, 108),
    "nearest_frontier": (8.6, 17.2, 105),
    "next_best_view": (13.1, 26.2, 113),
    "planning_based": (8.5, 17.0, 105),
    "random_frontier": (54.1, 108.2, 118),
}


@pytest.mark.parametrize("name", sorted(EPISODES))
def test_classical_episodes_are_pinned(name):
    world = ExplorationWorld(random_map(7, size=96), WorldConfig(n_robots=2, sensor_range_m=3.0))
    params = {"seed": 3} if name == "random_frontier" else {}
    m = run_episode(world, make_method(name, **params), seed=11)
    assert (m.time_s, m.distance_m, m.decisions) == pytest.approx(EPISODES[name], abs=1e-9)


def test_env_rollout_is_pinned():
    maps = [random_map(s, size=40) for s in range(2)]
    env = ExplorationEnv(maps, WorldConfig(n_robots=2, sensor_range_m=1.5), seed=5, distances=True)
    td = env.rollout(30, MaskedRandomPolicy(seed=0), break_when_any_done=False)
    # re-pinned for issue 14: with a 1.5 m LiDAR these episodes had stopped far below 99 % and called it done
    assert float(td["next", "agents", "reward"].sum()) == pytest.approx(-417.20001220703125, abs=1e-4)
    distances = float(td["next", "agents", "observation", "target_distance"].sum())
    assert distances == pytest.approx(1983.542236328125, rel=1e-6)


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the pinned floats were computed on one thread
    yield
    torch.set_num_threads(threads)


@pytest.mark.slow
def test_tiny_training_run_is_pinned(tmp_path, one_thread):
    out = tmp_path / "run"
    overrides = ["preset=smoke", f"out={out}", "trainer.episodes=4", "model.distances=true",
                 "model.head.skip=true", "model.critic.linear_travel=true",
                 "trainer.torch_threads=1"]  # the pinned floats were computed on one thread, on any machine
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = OmegaConf.to_object(compose("train", overrides=overrides))
    train(cfg, out)
    rows = list(csv.DictReader(open(out / "train.csv")))
    got = [(r["return"], r["time_s"], r["loss_actor"], r["loss_value"], r["updates"]) for r in rows]
    # re-pinned for decisions in turn by default (model.turns: one env step per deciding robot, so
    # more frames and updates) and an LSTM that advances only on the robot's own decisions; then
    # (issue 14) for episodes that end only when nothing reachable is left to see (the world), the
    # uniform slice sampler (the losses) and the checkpoint after episode 2's batch, after which
    # every env starts a new episode
    assert got == [
        ("-25.93", "7.800000190734863", "0.06557", "0.1472", "2"),
        ("-95.03", "8.100000381469727", "0.04508", "0.00216", "4"),
        ("-132.72", "6.5", "0.05398", "0.00247", "7"),
        ("-32.47", "6.400000095367432", "0.0688", "0.00166", "8"),
    ]
    evals = [(r["time_s"], r["nf_time_s"], r["rf_time_s"]) for r in csv.DictReader(open(out / "eval.csv"))]
    assert evals == [("5.95", "4.2", "6.35"), ("6.1", "4.2", "6.35"), ("5.35", "4.2", "6.35")]
