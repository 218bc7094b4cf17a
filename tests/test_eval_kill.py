"""kill -9 during tbde-eval, then the same command: the final results.csv is the uninterrupted run's. A line
cut short at any byte is never read as a row; the lock file a killed run leaves does not block the rerun;
the killed run's pool workers die with it."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

import tbde.evaluation.sweep as sweep_mod
from tbde.evaluation import Sweep, random_maps, run_sweep
from tbde.evaluation.store import read_rows, write_rows
from tbde.evaluation.sweep import CURVE_COLUMNS, RESULT_COLUMNS

#: 16 episodes of about a tenth of a second: a kill after the second row lands mid-sweep
ARGS = ["n_maps=4", "runs=2", "team_sizes=[2]", "methods=[nearest_frontier,random_frontier]", "map_size=100",
        "env.sensor_range_m=4.0", "env.min_frontier_size=5", "progress=false"]


def without_wall_s(path: pathlib.Path) -> list[str]:
    """The lines of a results.csv without wall_s (the one column that is not a function of the seeds)."""
    drop = RESULT_COLUMNS.index("wall_s")
    return [",".join(f for i, f in enumerate(line.split(",")) if i != drop)
            for line in path.read_text().splitlines()]


def children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (the pool's workers, spawned: their command lines differ)."""
    kids = set()
    for proc in pathlib.Path("/proc").glob("[0-9]*"):
        try:
            stat = (proc / "stat").read_text()
        except OSError:  # gone meanwhile
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            kids.add(int(proc.name))
    return kids


def running(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":  # a zombie has exited
            alive.add(pid)
    return alive


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_then_the_same_command_gives_the_uninterrupted_results(tmp_path, compose_cfg):
    from tbde.cli.evaluate import build_sweep

    ref = tmp_path / "uninterrupted"
    run_sweep(build_sweep(compose_cfg("eval", *ARGS)), ref, workers=1, progress=False)
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "tbde.cli.evaluate", f"out={out}", *ARGS, "workers=2"]
    with open(tmp_path / "first.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while len(read_rows(out / "results.csv", RESULT_COLUMNS)) < 2 and proc.poll() is None:
        assert time.monotonic() < deadline, "no rows after 120 s"
        time.sleep(0.01)
    workers = children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, (tmp_path / "first.log").read_text()
    assert 2 <= len(read_rows(out / "results.csv", RESULT_COLUMNS)) < 16, "the kill came after the sweep"
    assert (out / ".lock").read_text().strip() == str(proc.pid)  # a stale lock file
    assert len(workers) >= 2  # the pool's workers (and its resource tracker) ...
    deadline = time.monotonic() + 20
    try:
        while running(workers):  # ... die with the killed run
            assert time.monotonic() < deadline, f"workers of the killed run live on: {running(workers)}"
            time.sleep(0.1)
    finally:
        for pid in running(workers):
            os.kill(pid, signal.SIGKILL)
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stderr
    assert without_wall_s(out / "results.csv") == without_wall_s(ref / "results.csv")
    assert (out / "curves.csv").read_bytes() == (ref / "curves.csv").read_bytes()
    assert not (out / ".lock").exists()


def test_a_line_cut_short_at_any_byte_is_not_a_row(tmp_path):
    rows = [{c: str(100 * i + k) if c in RESULT_COLUMNS.types else f"{c}{i}"
             for k, c in enumerate(RESULT_COLUMNS)} for i in range(3)]
    path = tmp_path / "results.csv"
    write_rows(path, RESULT_COLUMNS, rows, "w")
    data = path.read_bytes()
    last = data.rstrip(b"\n").rfind(b"\n") + 1  # where the last row starts
    for cut in range(last, len(data)):  # every prefix of the last row, up to all but its newline
        path.write_bytes(data[:cut])
        assert read_rows(path, RESULT_COLUMNS) == rows[:2], data[last:cut]
    path.write_bytes(data)
    assert read_rows(path, RESULT_COLUMNS) == rows
    for cut in range(0, last):  # inside the header or an earlier row: the rows before the cut only
        path.write_bytes(data[:cut])
        assert rows[: max(0, data[:cut].count(b"\n") - 1)] == read_rows(path, RESULT_COLUMNS)
    # a crash of the machine can leave NUL bytes where a row should be; a line with a field too many is no row
    path.write_bytes(data + b"\x00" * 40 + b"\n" + data.splitlines(keepends=True)[1].replace(b"\n", b",x\n"))
    assert read_rows(path, RESULT_COLUMNS) == rows


def test_resuming_after_a_row_cut_inside_its_last_field(tmp_path, small_world, monkeypatch):
    """Every field present but wall_s cut short and no newline: the old reader took that for a row."""
    sweep = Sweep(methods=("nearest_frontier", "random_frontier"), team_sizes=(2,), comm_ranges_m=(5.0,),
                  maps=random_maps(1, 1_000_000, size=100), runs=1, world=small_world())
    run_sweep(sweep, tmp_path / "ref", workers=1, progress=False)
    out = tmp_path / "out"
    out.mkdir()
    for name in ("sweep.json", "curves.csv"):
        (out / name).write_bytes((tmp_path / "ref" / name).read_bytes())
    full = (tmp_path / "ref" / "results.csv").read_text()
    (out / "results.csv").write_text(full[:-3])  # "...,0.0123\n" -> "...,0.01"
    assert len(read_rows(out / "results.csv", RESULT_COLUMNS)) == 1
    ran = []
    real = sweep_mod.run_task
    monkeypatch.setattr(sweep_mod, "run_task", lambda sw, t: ran.append(t.method) or real(sw, t))
    run_sweep(sweep, out, workers=1, progress=False)
    assert ran == ["random_frontier"]
    assert without_wall_s(out / "results.csv") == without_wall_s(tmp_path / "ref" / "results.csv")
    assert (out / "curves.csv").read_bytes() == (tmp_path / "ref" / "curves.csv").read_bytes()
    assert len(read_rows(out / "curves.csv", CURVE_COLUMNS)) > 2


def test_a_kill_during_a_rewrite_leaves_the_old_file_or_the_new_one(tmp_path, monkeypatch):
    path = tmp_path / "results.csv"
    old = [{c: "a" for c in RESULT_COLUMNS}]
    write_rows(path, RESULT_COLUMNS, old, "w")
    before = path.read_bytes()

    def killed(*args):
        raise KeyboardInterrupt  # stands for a kill between writing the new file and its rename

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        write_rows(path, RESULT_COLUMNS, [{c: "b" for c in RESULT_COLUMNS}] * 3, "w")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]  # no temporary file left
