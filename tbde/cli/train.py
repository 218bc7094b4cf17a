"""`tbde-train`: TBDE-Net trained with MADDPG (Hydra entry point; the loop is `tbde.training.trainer`)."""

from __future__ import annotations

import json
import pathlib
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from tbde.cli.configs import CONFIG_DIR
from tbde.training.config import TrainConfig
from tbde.training.trainer import TrainingError, train


def to_train_config(cfg: DictConfig) -> TrainConfig:
    """The typed config; a value out of its range raises ConfigError naming the field."""
    return OmegaConf.to_object(cfg)


@hydra.main(config_path=CONFIG_DIR, config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    try:
        typed = to_train_config(cfg)
        out = pathlib.Path(typed.out) if typed.out else pathlib.Path(HydraConfig.get().runtime.output_dir)
        summary = train(typed, out)
    except (ValueError, TrainingError) as err:
        print(f"tbde-train: {err}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(summary, default=str))


if __name__ == "__main__":
    main()
