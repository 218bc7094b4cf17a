"""What every command shares: the one folder it writes, its worker count, and one line for a refusal.

Hydra writes nothing of its own (each ``tbde/configs/<command>.yaml``: no run folder, no ``.hydra``, no log
file), so every file a command writes lies under its ``out=`` or, without one, under a new run folder
``runs/<command>/<date>``. A command refused before it wrote anything leaves no folder behind.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import pathlib
import sys

from tbde.config import ConfigError
from tbde.world.budget import check_world_memory


def default_run_folder(command: str) -> pathlib.Path:
    """``runs/<command>/<date>`` (with ``-2``, ``-3``... when a run of the same second has it)."""
    base = pathlib.Path("runs") / command / datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    folder, k = base, 1
    while folder.exists():
        k += 1
        folder = base.with_name(f"{base.name}-{k}")
    return folder


def check_writable(out: pathlib.Path, field: str = "out") -> pathlib.Path:
    """``out``, refused early if it is a file or lies under one (the folder itself is made when used)."""
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{field}={str(out)!r}: {'it' if probe == out else probe} is a file, not a folder")
    return out


@contextlib.contextmanager
def owned_folder(out: pathlib.Path, field: str = "out"):
    """Make ``out`` and run the command's body in it; if the body fails, remove the folders this made and
    left empty (never a file: what a failed run wrote stays, to resume from)."""
    check_writable(out, field)
    created = []
    probe = out
    while not probe.exists():
        created.append(probe)
        probe = probe.parent
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError(f"{field}={str(out)!r} cannot be made: {err.strerror or err}") from None
        if not os.access(out, os.W_OK | os.X_OK):
            raise ConfigError(f"{field}={str(out)!r}: no permission to write in it")
        yield out
    except BaseException:
        for folder in created:  # deepest first
            try:
                folder.rmdir()  # only if empty
            except OSError:
                break
        raise


def capped_workers(workers: int, field: str = "workers") -> int:
    """``workers``, or the CPUs this process may use if it asks for more (with a warning)."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if workers > cpus:
        print(f"warning: {field}={workers} is more than the {cpus} CPUs here; using {field}={cpus}",
              file=sys.stderr)
        return cpus
    return workers


def sweep_folder(out: str | None, command: str) -> pathlib.Path:
    """A sweep's folder: ``out=`` (checked now, made when used), else a new ``runs/<command>/<date>``."""
    return check_writable(pathlib.Path(out)) if out else default_run_folder(command)


def sweep_workers(cfg, maps, team_sizes) -> int:
    """The local processes of a sweep's ``workers=`` (capped at the CPUs; Ray tasks are the cluster's),
    refused if its largest world, once per process, cannot fit in memory."""
    local = cfg.launcher == "local"
    workers = capped_workers(cfg.workers) if local else cfg.workers
    check_sweep_memory(maps, team_sizes, workers if local else 1)
    return workers


def check_sweep_memory(maps, team_sizes, workers: int) -> None:
    """Refuse a sweep whose largest world, once per worker, cannot fit in this machine's memory."""
    if maps.kind == "random":
        shape = (maps.size, maps.size)
    else:
        shape = max((maps.load(i).shape for i in maps.ids), key=lambda s: s[0] * s[1])
    check_world_memory(shape, max(team_sizes), copies=workers, what="the largest map's world",
                       settings="fewer workers=, smaller maps or a smaller map_size=")


def refuse(command: str, err: BaseException, code: int = 2):
    print(f"{command}: {err}", file=sys.stderr)
    sys.exit(code)


def interrupted(command: str, out: pathlib.Path | None, how: str):
    """Ctrl-C: one line saying how to go on, not a traceback."""
    where = f"; {how}" if out is not None and how else ""
    print(f"\n{command}: interrupted{where}", file=sys.stderr)
    sys.exit(130)
