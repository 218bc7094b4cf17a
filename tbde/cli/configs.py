"""Every schema registered in Hydra's ConfigStore: the roots of the four commands and the groups.

``tbde/configs/*.yaml`` hold only the defaults lists, presets and named protocols; every other default
is a dataclass field (``tbde-train --cfg job`` prints the composed config). They are package data, so a
wheel installed anywhere runs the four commands from any folder.
"""

from __future__ import annotations

import pathlib

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from tbde.config import ConfigError
from tbde.evaluation.config import EvalConfig, ExploreConfig, ProtocolConfig
from tbde.evaluation.sim_run_config import SimRunConfig
from tbde.methods.config import METHODS, method_schema
from tbde.networks.config import CandidatesConfig, DMEDRLConfig, ModelConfig, TBDENetConfig
from tbde.objectives.config import AlgoConfig
from tbde.training.config import CollectorConfig, LoggerConfig, TrainConfig, TrainerConfig
from tbde.training.registry import OBJECTIVES
from tbde.world.config import WorldConfig

#: an absolute path (hydra.main takes it as is), inside the installed package: editable or wheel alike
CONFIG_DIR = str(pathlib.Path(__file__).resolve().parents[1] / "configs")


def register() -> None:
    cs = ConfigStore.instance()
    # the algo and model nodes are their base types, so that any objective's and any model's config can
    # be merged into them (a TrainConfig instance would check them: the schema is built from the class)
    train = OmegaConf.structured(TrainConfig)
    train.algo, train.model = OmegaConf.structured(AlgoConfig), OmegaConf.structured(ModelConfig)
    cs.store(name="train_schema", node=train)
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="explore_schema", node=ExploreConfig)
    cs.store(name="sim_schema", node=SimRunConfig)
    cs.store(group="env", name="default", node=WorldConfig)
    # one schema per model; model=cnn is tbde on the CNN encoder (configs/model/cnn.yaml)
    for name, model in (("tbde", TBDENetConfig), ("dme_drl", DMEDRLConfig),
                        ("tbde_candidates", CandidatesConfig)):
        cs.store(group="model", name=name, node=model)
    for name, entry in OBJECTIVES.items():  # every registered objective (tbde.training.registry)
        cs.store(group="algo", name=name, node=entry.config)
    cs.store(group="trainer", name="default", node=TrainerConfig)
    cs.store(group="collector", name="default", node=CollectorConfig)
    cs.store(group="logger", name="wandb", node=LoggerConfig)
    cs.store(group="logger", name="csv", node=LoggerConfig(backend="csv", mode="disabled"))
    cs.store(group="protocol", name="quick", node=ProtocolConfig)
    for name in METHODS:
        cs.store(group="method", name=name, node=method_schema(name))


def group_options() -> dict[str, list[str]]:
    """Every config group and its options: the ConfigStore's and the yaml files'."""
    options: dict[str, set[str]] = {}
    for group, entries in ConfigStore.instance().repo.items():
        if isinstance(entries, dict):
            options.setdefault(group, set()).update(n.removesuffix(".yaml") for n in entries)
    for folder in pathlib.Path(CONFIG_DIR).iterdir():
        if folder.is_dir():
            options.setdefault(folder.name, set()).update(f.stem for f in folder.glob("*.yaml"))
    return {g: sorted(names) for g, names in options.items()}


def check_group_picks(overrides: list[str]) -> None:
    """``group=name`` overrides must name an option: Hydra crashes with a TypeError on ``method=[1,-1]``
    or a list and refuses ``method=null`` without saying which names there are."""
    groups = group_options()
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or key not in groups:
            continue
        if value not in groups[key]:
            raise ConfigError(f"{key} must be one of {groups[key]}, got {value!r}")


register()
