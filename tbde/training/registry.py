"""The objectives ``tbde-train`` knows, by name (``algo=<name>``): each registered once, with its config
class (a `tbde.objectives.config.AlgoConfig`) and its learner (a `tbde.training.learners.Learner`).

The Hydra ``algo`` group (`tbde.cli.configs.register`), the config's validation (``TrainConfig``) and
the trainer's learner (`make_learner`) all read `OBJECTIVES`, so a new objective is one call::

    register_objective("my_algo", MyAlgoConfig, MyAlgoLearner)   # then tbde-train algo=my_algo

(run it where the command imports it, e.g. in a module imported before `tbde.cli.configs.register`).
"""

from __future__ import annotations

from dataclasses import dataclass

from tbde.config import ConfigError
from tbde.objectives.config import AlgoConfig, MADDPGConfig, PPOConfig
from tbde.training.learners import Learner, MADDPGLearner, PPOLearner


@dataclass(frozen=True)
class Objective:
    """An objective: its ``name`` (``algo=<name>``, and its config's ``name``), its config schema and
    the learner the trainer builds from ``(cfg, actor, map_shape, device)``."""

    name: str
    config: type[AlgoConfig]
    learner: type[Learner]


#: every registered objective by name
OBJECTIVES: dict[str, Objective] = {}


def register_objective(name: str, config: type[AlgoConfig], learner: type[Learner]) -> Objective:
    """Register an objective (a name taken already is refused); returns its entry."""
    if name in OBJECTIVES:
        raise ValueError(f"objective {name!r} is registered already ({OBJECTIVES[name]})")
    if not (isinstance(config, type) and issubclass(config, AlgoConfig)):
        raise TypeError(f"objective {name!r}: its config must be an AlgoConfig subclass, got {config!r}")
    if not (isinstance(learner, type) and issubclass(learner, Learner)):
        raise TypeError(f"objective {name!r}: its learner must be a Learner subclass, got {learner!r}")
    if config().name != name:
        raise ValueError(f"objective {name!r}: {config.__name__}.name defaults to {config().name!r}")
    OBJECTIVES[name] = entry = Objective(name, config, learner)
    return entry


def objective(name: str) -> Objective:
    """The objective registered as ``name``; ConfigError naming the registered ones."""
    if name not in OBJECTIVES:
        raise ConfigError(f"algo.name must be one of {sorted(OBJECTIVES)} (algo=<name>), got {name!r}")
    return OBJECTIVES[name]


def objective_of(algo: AlgoConfig) -> Objective:
    """The objective of a config; ConfigError unless it is that objective's config class."""
    entry = objective(algo.name)
    if not isinstance(algo, entry.config):
        raise ConfigError(f"algo: objective {algo.name!r} takes a {entry.config.__name__}, got "
                          f"{type(algo).__name__} (pick it with algo={algo.name})")
    return entry


def make_learner(cfg, actor, map_shape: tuple[int, int], device) -> Learner:
    """The learner of ``cfg.algo``'s objective for ``actor`` (``cfg``: the run's TrainConfig)."""
    return objective_of(cfg.algo).learner(cfg, actor, map_shape, device)


register_objective("maddpg", MADDPGConfig, MADDPGLearner)
register_objective("ppo", PPOConfig, PPOLearner)
