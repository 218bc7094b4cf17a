"""`tbde-train`: TBDE-Net trained with MADDPG (Hydra entry point; the loop is `tbde.training.trainer`)."""

from __future__ import annotations

import json
import pathlib
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from tbde.cli.configs import CONFIG_DIR
from tbde.training.checkpoints import resolve_resume, run_folder
from tbde.training.config import TrainConfig
from tbde.training.trainer import TrainingError, train


def to_train_config(cfg: DictConfig) -> TrainConfig:
    """The typed config; a value out of its range raises ConfigError naming the field."""
    return OmegaConf.to_object(cfg)


def output_folder(cfg: TrainConfig) -> pathlib.Path:
    """``out=``; else a resumed run's own folder (it goes on there); else Hydra's new run folder."""
    if cfg.out:
        return pathlib.Path(cfg.out)
    if cfg.resume:
        folder = run_folder(resolve_resume(cfg.resume))
        if folder is not None:
            return folder
    return pathlib.Path(HydraConfig.get().runtime.output_dir)


@hydra.main(config_path=CONFIG_DIR, config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    try:
        typed = to_train_config(cfg)
        summary = train(typed, output_folder(typed))
    except (ValueError, TrainingError) as err:
        print(f"tbde-train: {err}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(summary, default=str))


if __name__ == "__main__":
    main()
