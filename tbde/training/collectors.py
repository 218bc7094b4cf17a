"""The training envs and TorchRL collectors: Collector (one worker), MultiSyncCollector (several
processes) or RayCollector (``collector=ray``: remote collectors on a Ray cluster,
`tbde.training.ray_collector`).

Every worker's env carries `RunState`, so that ``collector.state_dict()`` holds, per worker, the
env's random state and (in a worker process) the process's torch random state: a checkpoint
stores them and a resumed run hands them back with ``load_state_dict``. The world's state in the
middle of an episode is not serialisable, so a checkpoint is a barrier: right after it every
worker resets its env (`restart`), in the run that goes on as in a resumed one, and both continue
identically.
"""

from __future__ import annotations

import dataclasses
import io
import os
import warnings

import torch
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv
from torchrl.envs.transforms import Transform
from torchrl.weight_update import SharedMemWeightSyncScheme

from tbde.config import RayConfig
from tbde.envs.keys import EPISODE_REWARD, REWARD
from tbde.envs.torchrl_env import ExplorationEnv
from tbde.networks.factory import declared_env_options
from tbde.networks.memory import find_lstm, primer
from tbde.training.config import CollectorConfig
from tbde.world.config import WorldConfig
from tbde.world.maps import GridMap

with warnings.catch_warnings():
    # importing torchrl.collectors (0.15) defines TorchRL's own deprecated WeightUpdaterBase subclasses,
    # each with a DeprecationWarning; nothing here uses them (weights go through WeightSyncSchemes)
    warnings.filterwarnings("ignore", r"Creating \w+ which inherits from WeightUpdaterBase",
                            DeprecationWarning)
    from torchrl.collectors import Collector, MultiSyncCollector


class RunState(Transform):
    """Carries its env's numpy random state and, in a worker process, the process's torch random
    state through the collector's ``state_dict`` (as the module's extra state).

    ``initial``: ``{"torch_seed": s}``, what a new worker process seeds torch with, at the env's
    first reset (before the policy's first call); a resumed run hands the checkpoint's states over
    afterwards (`restart`). ``owner_pid``: the learner's process, whose torch state the trainer
    keeps itself.
    """

    def __init__(self, initial: dict | None, owner_pid: int):
        super().__init__(in_keys=[], out_keys=[])
        self.initial, self.owner_pid = initial, owner_pid

    def _core(self):
        return self.parent.base_env.core

    def _remote(self) -> bool:
        return os.getpid() != self.owner_pid

    def _use(self, state: dict) -> None:
        if state.get("env") is not None:
            self._core().rng.bit_generator.state = state["env"]
        if self._remote():
            if state.get("torch") is not None:
                torch.set_rng_state(state["torch"])
            elif state.get("torch_seed") is not None:
                torch.manual_seed(state["torch_seed"])

    def _reset_env_preprocess(self, tensordict):
        if self.initial is not None:  # before the env draws its first episode
            self._use(self.initial)
            self.initial = None
        return tensordict

    def _reset(self, tensordict, tensordict_reset):
        return tensordict_reset

    def get_extra_state(self):
        state = {"env": self._core().rng.bit_generator.state,
                 "torch": torch.get_rng_state() if self._remote() else None}
        return _pack(state)

    def set_extra_state(self, state) -> None:
        self._use(unpack_state(state))


def unpack_state(packed) -> dict:
    # tensors and plain data only, as a checkpoint: this state is saved in one
    return torch.load(io.BytesIO(packed.cpu().numpy().tobytes()), weights_only=True)


class EnvFactory:
    """Picklable constructor of one worker's env: its seed and the transforms (`RunState`,
    episode-start flags, the episode return and, for an LSTM policy, its recurrent-state primer).
    The env emits what the policy's model declared (`tbde.networks.factory.env_options`)."""

    def __init__(self, maps: list[GridMap], world: WorldConfig, policy, n_agents: int, seed: int):
        self.maps, self.world, self.seed = maps, world, seed
        self.owner_pid = os.getpid()
        self.options = declared_env_options(policy)  # its observation groups and turns
        self.transforms = [InitTracker(), RewardSum(in_keys=[REWARD], out_keys=[EPISODE_REWARD])]
        if find_lstm(policy) is not None:
            self.transforms.append(primer(policy, n_agents))

    def __call__(self) -> TransformedEnv:
        env = ExplorationEnv(self.maps, self.world, seed=self.seed, **dataclasses.asdict(self.options))
        run_state = RunState({"torch_seed": self.seed}, self.owner_pid)
        return TransformedEnv(env, Compose(run_state, *[t.clone() for t in self.transforms]))


def worker_seed(run_seed: int, worker: int) -> int:
    return run_seed * 1000 + worker


def make_collector(cfg: CollectorConfig, ray_cfg: RayConfig, factories: list[EnvFactory], policy, device):
    """The collector of ``cfg.backend`` over one env per factory (one worker each)."""
    if cfg.backend == "ray":
        from tbde.training.ray_collector import make_ray_collector

        return make_ray_collector(cfg, ray_cfg, factories, policy)
    kwargs = dict(frames_per_batch=cfg.frames_per_batch, total_frames=-1, policy_device=device,
                  env_device="cpu", storing_device="cpu")
    if len(factories) == 1:
        return Collector(factories[0](), policy, **kwargs)
    # shared memory, not atomic: the workers read the learner's weights in place, so every update is seen
    # by the next batch (the collector waits between batches); TorchRL 0.16 makes atomic the default
    schemes = {"policy": SharedMemWeightSyncScheme(atomic=False)}
    return MultiSyncCollector(factories, policy, weight_sync_schemes=schemes, **kwargs)


def _worker_parts(collector, sd) -> list[dict]:
    """The per-worker entries of ``collector.state_dict()``, in worker order (views into ``sd``)."""
    if isinstance(collector, MultiSyncCollector):
        return [sd[f"worker{w}"] for w in range(collector.num_workers)]
    if isinstance(collector, Collector):
        return [sd]
    return list(sd)  # RayCollector: one state_dict per remote collector


def _state_key(env_sd) -> str:
    return next(k for k in env_sd if k.endswith("_extra_state"))


def _pack(state: dict) -> torch.Tensor:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return torch.frombuffer(bytearray(buffer.getvalue()), dtype=torch.uint8)  # survives a TensorDict


def snapshot(collector) -> tuple[object, list[dict]]:
    """(the collector's state_dict, every worker's random states), between two batches."""
    sd = collector.state_dict()
    parts = _worker_parts(collector, sd)
    return sd, [unpack_state(p["env_state_dict"][_state_key(p["env_state_dict"])]) for p in parts]


def restart(collector, sd, states: list[dict | None]) -> None:
    """Hand ``states`` (from `snapshot`; None: the worker keeps its own) to the workers of the
    collector whose state_dict is ``sd``, then reset every env."""
    parts = _worker_parts(collector, sd)
    for part, state in zip(parts, states, strict=False):
        if state is not None:
            env_sd = part["env_state_dict"]
            env_sd[_state_key(env_sd)] = _pack(state)
    if isinstance(collector, (Collector, MultiSyncCollector)):
        collector.load_state_dict(sd)
        collector.reset()
    else:
        collector.load_state_dict(parts)
        collector.map_fn("reset")


def sync_weights(collector, policy) -> None:
    """Push the learner's policy weights to the worker processes (none for an in-process Collector)."""
    if isinstance(collector, MultiSyncCollector):
        collector.update_policy_weights_()
    elif not isinstance(collector, Collector):
        from tbde.training.ray_collector import push_weights

        push_weights(collector, policy)
