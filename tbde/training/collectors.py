"""The training envs and TorchRL collectors: Collector (one worker) or MultiSyncCollector (several)."""

from __future__ import annotations

from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv

from tbde.envs.keys import EPISODE_REWARD, REWARD
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.modules.memory import find_lstm, primer
from tbde.modules.policy import policy_sectors, uses_distances
from tbde.training.config import CollectorConfig
from tbde.world.config import WorldConfig
from tbde.world.maps import GridMap


class EnvFactory:
    """Picklable constructor of one worker's env: its seed, the resumed RNG state, the transforms
    (episode-start flags, the episode return and, for an LSTM policy, its recurrent-state primer)."""

    def __init__(self, maps: list[GridMap], world: WorldConfig, policy, n_agents: int, seed: int,
                 rng_state: dict | None = None, candidates: int = 0, turns: bool = False):
        self.maps, self.world, self.seed, self.rng_state = maps, world, seed, rng_state
        self.candidates = candidates  # the candidate policy's tokens per robot
        self.turns = turns  # decisions in turn
        self.distances = uses_distances(policy)  # the model's extra observation keys
        self.sectors = policy_sectors(policy)
        self.transforms = [InitTracker(), RewardSum(in_keys=[REWARD], out_keys=[EPISODE_REWARD])]
        if find_lstm(policy) is not None:
            self.transforms.append(primer(policy, n_agents))

    def __call__(self) -> TransformedEnv:
        env = ExplorationEnv(self.maps, self.world, seed=self.seed, distances=self.distances,
                             candidates=self.candidates, turns=self.turns, sectors=self.sectors)
        if self.rng_state is not None:
            env.core.rng.bit_generator.state = self.rng_state
        return TransformedEnv(env, Compose(*[t.clone() for t in self.transforms]))


def worker_seed(run_seed: int, worker: int) -> int:
    return run_seed * 1000 + worker


def make_collector(cfg: CollectorConfig, factories: list[EnvFactory], policy, device):
    """(collector, env): the env is returned for one worker (its RNG state goes into checkpoints)."""
    kwargs = dict(frames_per_batch=cfg.frames_per_batch, total_frames=-1, policy_device=device,
                  env_device="cpu", storing_device="cpu")
    if len(factories) == 1:
        env = factories[0]()
        return Collector(env, policy, **kwargs), env
    return MultiSyncCollector(factories, policy, **kwargs), None
