"""Kill-safe training: ``kill -9`` of a real ``tbde-train``, then ``resume=<run folder>``, ends as the
uninterrupted run of the same seed does: the same CSV rows, counters, weights, optimiser states,
replay contents and every worker's random states."""

from __future__ import annotations

import csv
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest
import torch

from tbde.networks.checkpoint_file import FORMAT, load_checkpoint, save_checkpoint
from tbde.training import run_checkpoint
from tbde.training.run_checkpoint import resolve_resume

ROOT = pathlib.Path(__file__).resolve().parents[1]
EPISODES = 8
# checkpoints every 2 episodes (each at the end of the batch that reaches it), evaluations every 4
RUN = ["preset=smoke", "checkpoint.every_episodes=2", "checkpoint.keep=10", "eval.every_episodes=4"]


def _launch(tmp: pathlib.Path, name: str, *overrides: str) -> subprocess.Popen:
    """``tbde-train`` (as ``python -m tbde.cli.train``: this checkout's package) in its own session."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "disabled"}
    cmd = [sys.executable, "-m", "tbde.cli.train", *RUN, *overrides,
           f"hydra.run.dir={tmp / 'hydra' / name}", "hydra.output_subdir=null"]
    log = open(tmp / f"{name}.log", "w")
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _wait(proc: subprocess.Popen, tmp: pathlib.Path, name: str, timeout: float = 240) -> None:
    assert proc.wait(timeout=timeout) == 0, (tmp / f"{name}.log").read_text()[-3000:]


def _rows(path: pathlib.Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(open(path, newline=""))]


def _no_nan(t: torch.Tensor) -> torch.Tensor:
    return torch.nan_to_num(t, nan=-12345.0) if t.is_floating_point() else t


def same(x, y) -> bool:
    """Exact equality of nested checkpoint contents (NaN equals NaN: the overlap metric mid-episode)."""
    if isinstance(x, torch.Tensor):
        return isinstance(y, torch.Tensor) and x.shape == y.shape and torch.equal(_no_nan(x), _no_nan(y))
    if hasattr(x, "to_dict") and not isinstance(x, dict):
        x, y = x.to_dict(), y.to_dict()
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)):
        return len(x) == len(y) and all(same(a, b) for a, b in zip(x, y, strict=True))
    return x == y


def _assert_same_run(a: pathlib.Path, b: pathlib.Path) -> None:
    for name in ("train.csv", "eval.csv"):
        assert _rows(a / name) == _rows(b / name), name
    ca, cb = (load_checkpoint(p / "checkpoints" / "last.pt") for p in (a, b))
    counters = ("episodes", "frames", "updates", "rounds")
    assert [ca["counters"][k] for k in counters] == [cb["counters"][k] for k in counters]
    assert ca["counters"]["episodes"] == EPISODES
    assert {"loss", "optim", "replay", "sampler_rng"} <= set(ca["learner"])  # weights, Adam, replay, its rng
    for part in ("learner", "losses", "best", "log_rows", "held_out"):
        assert same(ca[part], cb[part]), part
    assert same(ca["rng"], cb["rng"]), "the learner process's and every worker's random states"


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.skipif(
    os.environ.get("TBDE_LONG_TESTS") is None, reason="~2 min on 2 cores: TBDE_LONG_TESTS=1"))])
def test_kill_9_then_resume_ends_as_the_uninterrupted_run(tmp_path, workers):
    a, b = tmp_path / "a", tmp_path / "b"
    w = f"collector.workers={workers}"
    whole = _launch(tmp_path, "a", f"out={a}", f"trainer.episodes={EPISODES}", w)
    # the run to kill goes on past EPISODES, so it is surely still running at the kill
    victim = _launch(tmp_path, "b", f"out={b}", "trainer.episodes=1000", w)
    deadline = time.monotonic() + 240
    while len(list((b / "checkpoints").glob("ep*.pt"))) < 2:  # a checkpoint beyond the first
        assert victim.poll() is None and time.monotonic() < deadline, (tmp_path / "b.log").read_text()[-3000:]
        time.sleep(0.02)
    os.killpg(victim.pid, signal.SIGKILL)  # the run and its collector workers, as kill -9 of the job
    victim.wait()
    kept = load_checkpoint(resolve_resume(str(b)))
    assert 2 <= kept["counters"]["episodes"] < EPISODES
    assert len(_rows(b / "train.csv")) >= kept["counters"]["episodes"]  # rows past it, to be dropped
    resumed = _launch(tmp_path, "c", f"resume={b}", f"trainer.episodes={EPISODES}", w)  # out: b itself
    _wait(resumed, tmp_path, "c")
    _wait(whole, tmp_path, "a")
    _assert_same_run(a, b)


# ------------------------------------------------------------------ last.pt and resume=
def test_last_pt_follows_the_newest_checkpoint_and_survives_pruning(tmp_path):
    folder = tmp_path / "checkpoints"
    for ep in (2, 4, 6):
        path = save_checkpoint(folder / f"ep{ep:07d}.pt", {"counters": {"episodes": ep}})
        run_checkpoint.link_last(path)
        run_checkpoint.prune(folder, keep=1)
    assert sorted(p.name for p in folder.iterdir()) == ["ep0000006.pt", "last.pt"]
    assert os.path.samefile(folder / "last.pt", folder / "ep0000006.pt")
    assert not (folder / "last.pt").is_symlink()
    (folder / "ep0000006.pt").unlink()  # last.pt is a file of its own, not a link that dangles
    assert load_checkpoint(folder / "last.pt")["counters"]["episodes"] == 6


def test_a_save_killed_mid_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    path = save_checkpoint(tmp_path / "last.pt", {"counters": {"episodes": 2}})

    def killed(obj, f, *args, **kwargs):
        f.write(b"\x80\x02partial")
        raise KeyboardInterrupt  # the process dies here

    monkeypatch.setattr(torch, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"counters": {"episodes": 4}})
    assert load_checkpoint(path)["counters"]["episodes"] == 2 and load_checkpoint(path)["format"] == FORMAT
    run_checkpoint.clean_partial(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]


def test_resume_takes_a_run_folder_and_names_the_field(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(ValueError, match="resume=.*no checkpoint"):
        (run / "checkpoints").mkdir(parents=True)
        resolve_resume(str(run))
    with pytest.raises(ValueError, match="resume=.*does not exist"):
        resolve_resume(str(tmp_path / "missing"))
    old = save_checkpoint(run / "checkpoints" / "ep0000300.pt", {})
    newer = save_checkpoint(run / "checkpoints" / "ep0000320.pt", {})
    save_checkpoint(run / "checkpoints" / "best.pt", {})
    assert resolve_resume(str(run)) == newer  # a run from before last.pt was kept: its newest
    run_checkpoint.link_last(old)
    assert resolve_resume(str(run)) == run / "checkpoints" / "last.pt"
    assert run_checkpoint.run_folder(resolve_resume(str(run))) == run.resolve()
    # resumed in its own folder from ep300: ep320 belongs to the continuation it replaces
    run_checkpoint.rewind(run / "checkpoints", old, 300)
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["best.pt", "ep0000300.pt", "last.pt"]
    assert os.path.samefile(run / "checkpoints" / "last.pt", old) and newer != old
