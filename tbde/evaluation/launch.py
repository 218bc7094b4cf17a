"""Where a sweep's episodes run: in this process, in a pool of processes (``launcher=local``), or as Ray tasks
on a local Ray instance or a cluster (``launcher=ray``). Each task carries its own seeds and runs with one
torch thread, so an episode gives the same row wherever it runs; ``record`` sees each result as it finishes.

What travels to a Ray worker besides the task: the maps, loaded here (a map folder need not exist on the
workers), and the bytes of every ``checkpoint`` file the methods name, written once per node to a temporary
folder named by their hash. tbde itself must be installed on every node.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import signal
import sys
import tempfile
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from tbde.config import RayConfig
from tbde.evaluation.config import check_launcher
from tbde.evaluation.store import SweepError


def one_thread_per_worker() -> None:
    """Each worker runs one episode at a time: a learned policy gets one torch thread, so the workers do not
    oversubscribe the cores (set in the worker, never in the caller's process)."""
    import torch

    torch.set_num_threads(1)


def _pool_worker(parent: int) -> None:
    one_thread_per_worker()
    if sys.platform.startswith("linux"):
        # Die with the parent: after a kill -9 of tbde-eval the pool's workers would idle on forever.
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            return
        if os.getppid() != parent:  # the parent died before the prctl
            os._exit(1)


def run_tasks(fn, sweep, tasks: list, workers: int, record, launcher: str = "local",
              ray: RayConfig | None = None) -> None:
    """``record(fn(sweep, task))`` for every task, in the order they finish: in this process
    (``workers=1``), in a pool of ``workers`` processes, or as Ray tasks (``launcher="ray"``: one CPU
    each, ``workers`` unused)."""
    ray = ray if ray is not None else RayConfig()
    check_launcher(launcher, ray)
    if not tasks:  # a finished sweep run again: no Ray instance, no pool to start
        return
    if launcher == "ray":
        return _run_ray(fn, sweep, tasks, record, ray)
    if workers <= 1:
        for task in tasks:
            record(fn(sweep, task))
        return
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_pool_worker, initargs=(os.getpid(),))
    # The workers are spawned by the submits; they ignore SIGINT from birth (an ignored signal stays
    # ignored across exec), so Ctrl-C stops this process alone, which drops the pool: no worker tracebacks.
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        futures = [pool.submit(fn, sweep, t) for t in tasks]
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
    try:
        for future in as_completed(futures):
            record(future.result())
    except BaseException:
        # the running episodes are lost either way (rows are written here): do not wait for them; the
        # workers die with this process (PR_SET_PDEATHSIG)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _run_ray(fn, sweep, tasks: list, record, cfg: RayConfig) -> None:
    import ray

    started = not ray.is_initialized()  # a caller's Ray connection (e.g. a test's instance) is used as it is
    if started:
        try:
            if cfg.address:
                ray.init(address=cfg.address)
            else:
                ray.init(address="local", num_cpus=cfg.num_cpus, include_dashboard=False)
        except (ConnectionError, RuntimeError) as err:
            raise SweepError(f"launcher=ray, ray.address={cfg.address!r}: no Ray cluster to run on ({err}); "
                             f"start one with `ray start --head` (docs/cluster.md) or leave ray.address null "
                             f"for a local instance") from err
    pending = []
    try:
        payload = ray.put(_shipped(sweep))  # once in the object store, not once per task
        remote = ray.remote(num_cpus=1)(_ray_task)
        pending = [remote.remote(fn, payload, task) for task in tasks]
        while pending:  # record each result as it finishes: a killed run keeps what it finished
            ready, pending = ray.wait(pending, num_returns=1)
            record(ray.get(ready[0]))
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


@dataclasses.dataclass(frozen=True)
class LoadedMaps:
    """A MapSource's maps, loaded by the caller and shipped with the tasks."""

    kind: str
    ids: tuple[str, ...]
    folder: str | None
    size: int
    grids: dict = dataclasses.field(hash=False, compare=False)

    def load(self, map_id: str):
        return self.grids[map_id]


def _shipped(sweep):
    """(the sweep with its maps loaded, {checkpoint path: (sha256, file name, bytes)})."""
    maps = sweep.maps
    loaded = LoadedMaps(maps.kind, maps.ids, maps.folder, maps.size, {i: maps.load(i) for i in maps.ids})
    files = {}
    for params in sweep.method_params.values():
        path = params.get("checkpoint")
        if path is not None and pathlib.Path(path).is_file() and str(path) not in files:
            data = pathlib.Path(path).read_bytes()
            files[str(path)] = (hashlib.sha256(data).hexdigest(), pathlib.Path(path).name,
                                np.frombuffer(data, np.uint8))
    return dataclasses.replace(sweep, maps=loaded), files


def _ray_task(fn, payload, task):
    one_thread_per_worker()
    sweep, files = payload
    if files:
        local = {path: _materialize(*item) for path, item in files.items()}
        sweep = dataclasses.replace(sweep, method_params={
            name: ({**p, "checkpoint": local.get(str(p["checkpoint"]), p["checkpoint"])} if "checkpoint" in p
                   else p)
            for name, p in sweep.method_params.items()
        })
    return fn(sweep, task)


def _materialize(sha: str, name: str, data: np.ndarray) -> str:
    """A shipped file on this node: written once (atomically: several workers may share a node)."""
    target = pathlib.Path(tempfile.gettempdir()) / "tbde-ray" / sha[:16] / name
    if not (target.is_file() and target.stat().st_size == data.nbytes):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{name}.{os.getpid()}.tmp")
        tmp.write_bytes(data.tobytes())
        os.replace(tmp, target)
    return str(target)
