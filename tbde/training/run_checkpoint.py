"""What a training checkpoint holds and how a run is restored from one.

The file format itself (atomic save, format check, compatibility) is `tbde.networks.checkpoint_file`;
here: the trainer's payload, written from its state objects (each with ``state_dict()`` /
``load_state_dict()``), and restoring them; ``last.pt`` (a hard link to the newest checkpoint, so it
never dangles and costs no copy), the run folder ``resume=`` may name, and pruning the periodic ones.

A payload: the run's config; the policy (``model``, ``n_agents``, ``map_shape``, ``actor``: what
`load_policy` and `export_policy` read); the trainer's `Progress` at the top level (``counters``,
``best``, ``losses``, ``last_eval_episode``); ``learner`` (the objective's weights online and target,
its optimisers, its replay buffer and sampler state); ``held_out`` (the baselines' evaluation episodes);
``log_rows`` (the rows the run logs hold); ``rng`` (`RandomStreams`: the learner process's random
states and each collector worker's). Checkpoints written before the state objects (flat ``loss``,
``optim``, ``replay``, ``nf_eval``, ``rf_eval``, ``rng.replay``) are read through `upgrade_checkpoint`.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import shutil

from tbde.networks.checkpoint_file import CheckpointError, check_compatible, load_checkpoint

LAST = "last.pt"


def payload(trainer, replay: bool = True) -> dict:
    """Everything a resumed run needs; ``replay``: with the replay buffer (if the config keeps it)."""
    cfg = trainer.cfg
    return {
        "config": dataclasses.asdict(cfg),
        "model": dataclasses.asdict(cfg.model),
        "n_agents": trainer.n,
        "map_shape": list(trainer.map_shape),
        "actor": trainer.actor.state_dict(),
        **trainer.progress.state_dict(),
        "learner": trainer.learner.state_dict(data=replay and cfg.checkpoint.replay_buffer),
        "held_out": trainer.held_out.state_dict(),
        "log_rows": dict(trainer.log.rows),
        "rng": trainer.streams.state_dict(),
    }


def upgrade_checkpoint(ckpt: dict) -> dict:
    """A checkpoint in today's layout: one written before the state objects kept the learner's parts,
    the baselines' episodes and the replay sampler's state flat; they are gathered as those objects
    read them. A current checkpoint comes back as it is."""
    if "learner" in ckpt:
        return ckpt
    out = dict(ckpt)
    rng = dict(out["rng"])
    learner = {"loss": out.pop("loss"), "optim": out.pop("optim"), "sampler_rng": rng.pop("replay", None)}
    if "replay" in out:
        learner["replay"] = out.pop("replay")
    out.update(learner=learner, rng=rng,
               held_out={"nearest": out.pop("nf_eval", None), "random": out.pop("rf_eval", None)})
    return out


def restore(trainer, ckpt: dict, source: str) -> None:
    """Load ``ckpt`` into the trainer's state objects; raises CheckpointError if the weights do not fit."""
    ckpt = upgrade_checkpoint(ckpt)
    try:
        trainer.learner.load_state_dict(ckpt["learner"])
    except ValueError as err:
        raise CheckpointError(f"checkpoint {source}: {err}") from err
    trainer.progress.load_state_dict(ckpt)
    trainer.held_out.load_state_dict(ckpt["held_out"])
    trainer.streams.load_state_dict(ckpt["rng"])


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
