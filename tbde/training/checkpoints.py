"""What a training checkpoint holds and how a run is restored from one.

The file format itself (atomic save, format check, compatibility) is `tbde.modules.checkpoint`;
here: the trainer's payload (weights online and target, optimisers, counters, the best
evaluation, the baselines' evaluation episodes, every RNG state, optionally the replay buffer),
restoring it, and pruning the periodic ones.
"""

from __future__ import annotations

import dataclasses
import pathlib
import random

import torch

from tbde.modules.checkpoint import CheckpointError, check_compatible, load_checkpoint


def learned_state(loss) -> dict:
    """The loss module's weights (online and target): its ``*_params``, not the constants that
    come from the config (the value estimator's, PPO's clip and coefficients)."""
    return {k: v for k, v in loss.state_dict().items() if k.split(".", 1)[0].endswith("_params")}


def payload(trainer) -> dict:
    env_states = None if trainer.env is None else [trainer.env.base_env.core.rng.bit_generator.state]
    out = {
        "config": dataclasses.asdict(trainer.cfg),
        "model": dataclasses.asdict(trainer.cfg.model),
        "n_agents": trainer.n,
        "map_shape": list(trainer.map_shape),
        "loss": learned_state(trainer.loss),
        "actor": trainer.actor.state_dict(),
        "optim": {"actor": trainer.opt_actor.state_dict(), "critic": trainer.opt_critic.state_dict()},
        "counters": dict(trainer.counters),
        "best": dict(trainer.best),
        "nf_eval": trainer.held_out.nearest,
        "rf_eval": trainer.held_out.random,
        "rng": {
            "torch": torch.get_rng_state(),
            "python": random.getstate(),
            "replay": None if trainer.replay_rng is None else trainer.replay_rng.get_state(),
            "env": env_states,
        },
    }
    if trainer.cfg.checkpoint.replay_buffer:
        out["replay"] = trainer.replay.state_dict()
    return out


def restore(trainer, ckpt: dict, source: str) -> None:
    """Load ``ckpt`` into the trainer's parts; raises CheckpointError if the weights do not fit."""
    try:
        missing, unexpected = trainer.loss.load_state_dict(ckpt["loss"], strict=False)
        missing = [k for k in missing if k.split(".", 1)[0].endswith("_params")]
        if missing or unexpected:
            raise RuntimeError(f"missing keys {missing[:5]}, unexpected keys {unexpected[:5]}")
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {source}: the weights do not fit this model: {err}") from err
    trainer.opt_actor.load_state_dict(ckpt["optim"]["actor"])
    trainer.opt_critic.load_state_dict(ckpt["optim"]["critic"])
    trainer.counters.update(ckpt["counters"])
    trainer.best.update(ckpt.get("best", {}))
    trainer.held_out.nearest, trainer.held_out.random = ckpt.get("nf_eval"), ckpt.get("rf_eval")
    rng = ckpt["rng"]
    torch.set_rng_state(rng["torch"])
    random.setstate(rng["python"])
    trainer.env_rng_states = rng.get("env")
    if rng.get("replay") is not None and trainer.replay_rng is not None:
        trainer.replay_rng.set_state(rng["replay"])
    if "replay" in ckpt:
        trainer.replay.load_state_dict(ckpt["replay"])


def init_actor(trainer, path: str) -> None:
    """Start a new run from the actor of the checkpoint at ``path`` (``init=``): its weights only."""
    ckpt = load_checkpoint(path)
    check_compatible(ckpt, dataclasses.asdict(trainer.cfg.model), trainer.n, trainer.map_shape,
                     source=f"init checkpoint {path}", ignore=("turns",))  # turns: not in the weights
    try:
        trainer.actor.load_state_dict(ckpt["actor"])
    except RuntimeError as err:
        raise CheckpointError(f"init checkpoint {path}: its actor does not fit this model: {err}") from err
    trainer.learner.after_warm_start()  # the targets copy the loaded actor


def prune(folder: pathlib.Path, keep: int) -> None:
    """Delete all but the newest ``keep`` periodic checkpoints (ep<N>.pt)."""
    for old in sorted(folder.glob("ep*.pt"))[:-keep]:
        old.unlink()
