"""Training checkpoints: one ``torch.save`` file per checkpoint, written atomically.

A checkpoint holds the run's resolved config, the model config with the team size and map
shape it was built for, the loss module's state (online and target actor and critic), the
optimisers, the counters, every RNG state and (optionally) the replay buffer. ``load_policy``
rebuilds just the actor for evaluation (``tbde-eval methods=[tbde_net] checkpoint=...``).

Reading a checkpoint never runs code from it: a payload is tensors and plain data (dict, list, tuple,
str, int, float, bool, None) only, and ``torch.load(weights_only=True)`` refuses any other object
before building it, naming what the file asked for.
"""

from __future__ import annotations

import functools
import os
import pathlib
import pickle
import zipfile

import torch

from tbde.config import ConfigError
from tbde.networks.config import ModelConfig

FORMAT = "tbde-checkpoint/1"


class CheckpointError(ValueError):
    """A missing, unreadable or incompatible checkpoint."""


def save_checkpoint(path: str | os.PathLike, payload: dict) -> pathlib.Path:
    """Write ``payload`` to ``path`` through a temporary file, synced before and after the rename, so a
    crash (of the process or the machine) leaves the old file or the new one, never a torn one."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("wb") as f:
        torch.save({"format": FORMAT, **payload}, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    sync_folder(path.parent)
    return path


def sync_folder(folder: pathlib.Path) -> None:
    """fsync a folder, so a rename in it survives a power loss (where the file system can)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot sync a directory
        pass
    finally:
        os.close(fd)


def load_checkpoint(path: str | os.PathLike, map_location="cpu", mmap: bool = False) -> dict:
    """The checkpoint at ``path`` (``mmap``: its tensors mapped, read only when touched)."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise CheckpointError(f"checkpoint {str(path)!r} is a folder, not a checkpoint file "
                              "(resume= takes a run folder; checkpoint= and init= take a .pt file)")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip; a bare pickle is not read at all
        raise CheckpointError(f"{str(path)!r} is not a TBDE checkpoint (not a whole torch.save zip archive: "
                              "cut short, or another kind of file)")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as err:  # an object other than tensors and plain data: never built
        foreign = torch.serialization.get_unsafe_globals_in_checkpoint(path)
        if not foreign:
            raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {err}") from None
        listed = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
        raise CheckpointError(f"checkpoint {str(path)!r} was refused: it holds objects other than tensors "
                              f"and plain data ({listed}), which could run code when loaded; TBDE "
                              "checkpoints hold none") from None
    except Exception as err:  # a truncated or foreign file
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {err}") from err
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a TBDE checkpoint (expected format {FORMAT!r})")
    return ckpt


def check_compatible(
    ckpt: dict, model_cfg: dict, n_agents: int, map_shape: tuple[int, int], source: str = "checkpoint",
    ignore: tuple[str, ...] = (),
) -> None:
    """Raise CheckpointError listing every field where ``ckpt`` differs from the requested model."""
    problems = []
    saved = ckpt["model"]
    try:  # the saved model with today's defaults for fields it predates
        saved = ModelConfig.from_dict(saved).to_dict()
    except ConfigError as err:
        problems.append(f"model: {err}")
    any_size = saved.get("action_head") == "candidates" or (  # one copy of the weights for any team and map
        saved.get("head_type") == "pointer" and bool(saved.get("share_params")))
    if int(ckpt["n_agents"]) != int(n_agents) and not any_size:
        problems.append(
            f"team size: {source} has {ckpt['n_agents']} robots, the run asks for {n_agents} "
            "(one policy and critic per robot)"
        )
    if tuple(ckpt["map_shape"]) != tuple(map_shape) and not any_size:
        problems.append(
            f"map shape: {source} was built for {tuple(ckpt['map_shape'])}, the maps are {tuple(map_shape)}"
        )
    for key in sorted((set(saved) | set(model_cfg)) - set(ignore)):
        if saved.get(key) != model_cfg.get(key):
            problems.append(
                f"model.{key}: {source} has {saved.get(key)!r}, the run asks for {model_cfg.get(key)!r}"
            )
    if problems:
        raise CheckpointError(f"{source} does not match this run:\n  - " + "\n  - ".join(problems))


@functools.lru_cache(maxsize=4)
def _cached_policy(path: str, mtime: float, device: str):
    from tbde.networks.factory import build_actor_critic

    ckpt = load_checkpoint(path, map_location=device)
    actor, _ = build_actor_critic(ckpt["model"], tuple(ckpt["map_shape"]), int(ckpt["n_agents"]))
    try:
        actor.load_state_dict(ckpt["actor"])
    except RuntimeError as err:
        raise CheckpointError(
            f"checkpoint {path!r}: the actor weights do not fit its model config: {err}"
        ) from err
    actor.to(device).eval()
    meta = {k: ckpt[k] for k in ("model", "n_agents", "map_shape", "counters") if k in ckpt}
    return actor, meta


def load_policy(path: str | os.PathLike, device: str = "cpu"):
    """(actor, meta) from a checkpoint; cached per path and modification time."""
    p = pathlib.Path(path)
    if not p.is_file():
        load_checkpoint(p)  # raises, naming what it is instead
    return _cached_policy(str(p.resolve()), p.stat().st_mtime, str(device))


def export_policy(src: str | os.PathLike, dst: str | os.PathLike, **extra) -> pathlib.Path:
    """A small deployable checkpoint from a training one: the actor's weights, its model config,
    team size, map shape, counters and run config (no critic, targets, optimisers or replay).
    ``extra`` (e.g. ``command=``) is stored beside them. ``load_policy`` reads it."""
    ckpt = load_checkpoint(src)
    names = ("model", "n_agents", "map_shape", "actor", "counters", "config")
    keep = {k: ckpt[k] for k in names if k in ckpt}
    return save_checkpoint(dst, {**keep, **extra})
