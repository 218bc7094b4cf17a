"""What a training checkpoint holds and how a run is restored from one.

The file format itself (atomic save, format check, compatibility) is `tbde.modules.checkpoint`;
here: the trainer's payload (weights online and target, optimisers, counters, the best
evaluation, the baselines' evaluation episodes, the rows the run logs hold, every RNG state of
the learner and of each collector worker, the replay buffer), restoring it, ``last.pt`` (a hard
link to the newest checkpoint, so it never dangles and costs no copy), the run folder ``resume=``
may name, and pruning the periodic ones.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import random
import re
import shutil

import numpy as np
import torch

from tbde.modules.checkpoint import CheckpointError, check_compatible, load_checkpoint
from tbde.world.types import EpisodeMetrics

LAST = "last.pt"


def learned_state(loss) -> dict:
    """The loss module's weights (online and target): its ``*_params``, not the constants that
    come from the config (the value estimator's, PPO's clip and coefficients)."""
    return {k: v for k, v in loss.state_dict().items() if k.split(".", 1)[0].endswith("_params")}


def payload(trainer, replay: bool = True) -> dict:
    """Everything a resumed run needs; ``replay``: with the replay buffer (if the config keeps it)."""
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
        "nf_eval": metrics_state(trainer.held_out.nearest),
        "rf_eval": metrics_state(trainer.held_out.random),
        "losses": dict(trainer.losses),
        "last_eval_episode": trainer.last_eval_episode,
        "log_rows": dict(trainer.log.rows),
        "rng": {
            "torch": torch.get_rng_state(),
            "python": random.getstate(),
            "replay": None if _replay_rng(trainer) is None else _replay_rng(trainer).get_state(),
            "env": trainer.env_states,  # per worker: {"env": numpy state, "torch": its process's}
        },
    }
    if replay and trainer.cfg.checkpoint.replay_buffer and trainer.learner.keeps_replay:
        out["replay"] = trainer.replay.state_dict()
    return out


def metrics_state(episodes: list[EpisodeMetrics] | None) -> list[dict] | None:
    """Episodes as plain data (a checkpoint holds tensors and plain data only: it loads weights_only)."""
    if episodes is None:
        return None
    return [{k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in dataclasses.asdict(m).items()}
            for m in episodes]


def metrics_from_state(saved: list[dict] | None) -> list[EpisodeMetrics] | None:
    if saved is None:
        return None
    arrays = ("progress_t", "progress_coverage")
    return [EpisodeMetrics(**{k: np.asarray(v, dtype=np.float64) if k in arrays else v for k, v in m.items()})
            for m in saved]


def worker_states(saved) -> list[dict] | None:
    """The checkpoint's per-worker states (older checkpoints saved the env's numpy state alone)."""
    if saved is None:
        return None
    return [s if s is None or "env" in s else {"env": s, "torch": None} for s in saved]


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
    trainer.held_out.nearest = metrics_from_state(ckpt.get("nf_eval"))
    trainer.held_out.random = metrics_from_state(ckpt.get("rf_eval"))
    trainer.losses = dict(ckpt.get("losses", {}))
    trainer.last_eval_episode = ckpt.get("last_eval_episode")
    rng = ckpt["rng"]
    apply_rng(rng)
    trainer.resume_rng = rng  # applied again once the collector is built (building it may draw)
    trainer.env_states = worker_states(rng.get("env"))
    if "replay" in ckpt:
        trainer.replay.load_state_dict(ckpt["replay"])  # with a generator of its own
    if rng.get("replay") is not None and _replay_rng(trainer) is not None:
        _replay_rng(trainer).set_state(rng["replay"])


def _replay_rng(trainer):
    """The replay sampler's torch.Generator (loading a replay state replaces it)."""
    return getattr(trainer.replay, "_rng", None)


def apply_rng(rng: dict) -> None:
    """The learner process's random states (torch, python) from a checkpoint."""
    torch.set_rng_state(rng["torch"])
    random.setstate(rng["python"])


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
    """Delete all but the newest ``keep`` periodic checkpoints (ep<N>.pt; last.pt keeps its own link)."""
    for old in sorted(folder.glob("ep*.pt"))[:-keep]:
        old.unlink()


def link_last(path: pathlib.Path) -> pathlib.Path:
    """Make ``last.pt`` beside ``path`` the same file (a hard link, or a copy where the file system
    has none), replaced atomically: a kill at any point leaves the old or the new one."""
    last = path.parent / LAST
    if last.exists() and os.path.samefile(path, last):
        return last  # (a rename onto another link to the same file would do nothing)
    tmp = path.parent / (LAST + ".link")
    tmp.unlink(missing_ok=True)
    try:
        os.link(path, tmp)
    except OSError:
        shutil.copyfile(path, tmp)
    os.replace(tmp, last)
    return last


def clean_partial(folder: pathlib.Path) -> None:
    """Remove what a killed save left (the temporary files of `save_checkpoint` and `link_last`)."""
    for stale in (*folder.glob("*.pt.tmp"), *folder.glob(LAST + ".link")):
        stale.unlink(missing_ok=True)


def rewind(folder: pathlib.Path, resumed: pathlib.Path, episodes: int) -> None:
    """A run resumed in its own folder from ``resumed`` (at ``episodes``): the periodic checkpoints
    past it belong to the continuation it replaces (its rows are dropped too) and go; last.pt
    becomes ``resumed``, so a kill before the next checkpoint resumes from there again."""
    for later in folder.glob("ep*.pt"):
        if _episode_of(later) > episodes:
            later.unlink()
    if resumed.name != LAST:
        link_last(resumed)


def _episode_of(path: pathlib.Path) -> int:
    m = re.fullmatch(r"ep(\d+)\.pt", path.name)
    return int(m.group(1)) if m else -1


def resolve_resume(resume: str) -> pathlib.Path:
    """The checkpoint ``resume=`` names: a file, or a run folder (its checkpoints/last.pt, else its
    newest ep<N>.pt, which runs from before last.pt was kept current may lack)."""
    path = pathlib.Path(resume)
    if path.is_dir():
        folder = path / "checkpoints" if (path / "checkpoints").is_dir() else path
        if (folder / LAST).is_file():
            return folder / LAST
        periodic = sorted(folder.glob("ep*.pt"), key=_episode_of)
        if periodic:
            return periodic[-1]
        raise ValueError(f"resume={resume!r}: no checkpoint in this folder (looked for "
                         f"{folder / LAST} and {folder}/ep<N>.pt)")
    if not path.is_file():
        raise ValueError(f"resume={resume!r} does not exist (a checkpoint file, or a run folder "
                         "holding checkpoints/last.pt)")
    return path


def run_folder(checkpoint: pathlib.Path) -> pathlib.Path | None:
    """The run folder a checkpoint belongs to (<run>/checkpoints/<name>.pt), or None."""
    parent = checkpoint.resolve().parent
    return parent.parent if parent.name == "checkpoints" else None
