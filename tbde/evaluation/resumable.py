"""The one driver of a resumable sweep, shared by tbde-eval (Table 2) and tbde-sim (Table 3).

A sweep (``tbde.evaluation.sweep.Sweep``, ``tbde.evaluation.sim_protocol.SimSweep``) says what runs: its
``tasks()`` (each with a ``key``), ``identity()``, ``check()``, ``maps``, ``methods`` and ``method_params``.
Its `Ledger` says how the rows are kept in the folder: which CSV files, which settings file, which rows make
a task finished, what a finished task appends. `run_resumable` does the rest the same way for both: one
sweep per folder (``out/.lock``), the settings and input digests checked and recorded (sweep.json /
sim.json), the files rewritten clean, only the tasks not yet finished run (tbde.evaluation.launch), each
finished task appended at once (an interrupted sweep, even one killed with ``kill -9``, loses nothing done),
and at the end every file rewritten in the sweep's task order.
"""

from __future__ import annotations

import os
import pathlib
import sys
from collections.abc import Callable

from tqdm import tqdm

from tbde.config import RayConfig
from tbde.evaluation.config import check_launcher
from tbde.evaluation.launch import run_tasks
from tbde.evaluation.store import Columns, claim_folder, input_digests, read_rows, resume_record, write_rows


class Ledger:
    """How a sweep keeps its rows in its folder. A subclass sets the class attributes and ``key``."""

    command: str  # the command named when another process holds the folder
    settings: str  # the settings file (tbde.evaluation.store.resume_record)
    what: str = "a sweep"  # what the settings file holds, in a refusal
    files: tuple[tuple[str, Columns], ...]  # (file name, columns) of each CSV file; the first: the results

    def key(self, row: dict) -> tuple:
        """The key of the task a row belongs to (as the task's ``key``)."""
        raise NotImplementedError

    def finished(self, rows: list[dict]) -> tuple[list[dict], list[dict]]:
        """(the results rows counted against changed inputs, the rows of finished tasks that are kept)."""
        return rows, rows

    def appended(self, result) -> list[tuple[str, list[dict]]]:
        """What a finished task's ``result`` appends: (file name, rows), in this order."""
        return [(self.files[0][0], list(result))]

    def postfix(self, result) -> dict:
        """The progress bar's postfix after ``result``."""
        return {}

    def place(self, row: dict, order: dict[tuple, int]):
        """A row's place in the rewritten files: its task's index in ``order``; rows of a larger earlier
        sweep stay, after these, in their order."""
        return order.get(self.key(row), len(order))


def run_resumable(ledger: Ledger, sweep, out: str | os.PathLike, task_fn: Callable, workers: int = 1,
                  progress: bool = True, launcher: str = "local", ray: RayConfig | None = None) -> list[dict]:
    """Run ``task_fn(sweep, task)`` for every task not yet finished in ``out``; returns every results row.
    ``launcher``: ``"local"`` (``workers`` processes; 1: this one) or ``"ray"`` (Ray tasks; ``ray``: the
    cluster's address or the local instance's CPUs)."""
    out = pathlib.Path(out)
    ray = ray if ray is not None else RayConfig()
    check_launcher(launcher, ray)
    out.mkdir(parents=True, exist_ok=True)
    sweep.check()
    with claim_folder(out, ledger.command):
        (results_name, results_columns), *others = ledger.files
        results = out / results_name
        counted, kept = ledger.finished(read_rows(results, results_columns))
        inputs = input_digests(sweep.maps, sweep.methods, sweep.method_params)
        resume_record(out / ledger.settings, sweep.identity(), inputs, counted, results, ledger.what)
        done = {ledger.key(r) for r in kept}
        # Rewrite every file clean (atomically): drop a cut-short line and the rows of unfinished tasks.
        write_rows(results, results_columns, kept, "w")
        for name, columns in others:
            kept_here = [r for r in read_rows(out / name, columns) if ledger.key(r) in done]
            write_rows(out / name, columns, kept_here, "w")
        columns_of = dict(ledger.files)
        todo = [t for t in sweep.tasks() if t.key not in done]
        bar = episode_bar(len(sweep.tasks()), len(sweep.tasks()) - len(todo), progress)

        def record(result) -> None:
            for name, rows in ledger.appended(result):
                write_rows(out / name, columns_of[name], rows, "a")
            bar.set_postfix(**ledger.postfix(result), refresh=False)
            bar.update()

        try:
            run_tasks(task_fn, sweep, todo, workers, record, launcher, ray)
        finally:
            bar.close()
        # Rows were appended as tasks finished; in the sweep's task order the files are the same whatever the
        # launcher, the number of workers or the interruptions.
        order = {t.key: i for i, t in enumerate(sweep.tasks())}
        rows = sorted(read_rows(results, results_columns), key=lambda r: ledger.place(r, order))
        write_rows(results, results_columns, rows, "w")
        for name, columns in others:
            write_rows(out / name, columns,
                       sorted(read_rows(out / name, columns), key=lambda r: ledger.place(r, order)), "w")
        return rows


def episode_bar(total: int, done: int, progress: bool) -> tqdm:
    """The sweeps' progress bar: episodes done of ``total`` (resumed ones included), rate and ETA."""
    return tqdm(total=total, initial=done, unit="ep", desc="episodes", file=sys.stderr, disable=not progress,
                smoothing=0.05)
