"""The world as RL environments: TorchRL (`ExplorationEnv`), Gymnasium and PettingZoo.

All three sit on `tbde.envs.core.ExplorationCore` and emit what `tbde.envs.observation.observe`
builds, under the keys of `tbde.envs.keys`. Importing this package registers the Gymnasium id
"tbde/MultiRobotExploration-v0"; the torch-based names load on first use.
"""

from tbde.envs import gym_env as _gym_env

_gym_env.register()

_LAZY = {
    "ExplorationEnv": "tbde.envs.torchrl_env",
    "MaskedRandomPolicy": "tbde.envs.random_policy",
    "MultiRobotExplorationEnv": "tbde.envs.gym_env",
    "ExplorationCore": "tbde.envs.core",
    "MultiRobotExplorationParallelEnv": "tbde.envs.pettingzoo_env",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tbde.envs' has no attribute {name!r}")
