"""``tbde-train collector=ray``: TorchRL's RayCollector on a local Ray instance of 2 CPUs."""

from __future__ import annotations

import os
import sys

import pytest
import torch

from tbde.networks.checkpoint_file import load_checkpoint
from tbde.training import collectors
from tbde.training.ray_collector import remote_weights, require_ray
from tbde.training.trainer import train

# one xdist worker runs this module: its module fixture is built once
pytestmark = pytest.mark.xdist_group("train_ray")


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def test_without_ray_the_option_names_the_field_and_the_extra(monkeypatch, tiny_cfg, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails
    with pytest.raises(ValueError, match=r"collector.backend=ray.*tbde\[ray\]"):
        require_ray()
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=r"collector.backend=ray.*tbde\[ray\]"):
        train(tiny_cfg(out, "collector=ray", "trainer.episodes=1", "eval.every_episodes=0"), out)


def test_ray_settings_are_checked(tiny_cfg):
    with pytest.raises(ValueError, match="ray.num_cpus"):
        tiny_cfg("unused", "collector=ray", "ray.address=auto", "ray.num_cpus=2")
    with pytest.raises(ValueError, match="collector.weight_sync_every"):
        tiny_cfg("unused", "collector=ray", "collector.weight_sync_every=0")


@pytest.mark.slow
def test_tiny_training_on_ray_collectors(local_ray, tiny_cfg, tmp_path, monkeypatch):
    """Frames are counted from the remote batches, the learner's weights reach every remote
    collector after each update round, and the checkpoint holds each remote worker's random states."""
    pushes = []
    sync = collectors.sync_weights

    def checked(collector, policy):
        sync(collector, policy)
        mine = [v.detach().cpu() for v in policy.state_dict().values()]
        for theirs in remote_weights(collector):
            assert len(theirs) == len(mine)
            assert all(torch.equal(a, b) for a, b in zip(theirs.values(), mine, strict=True))
        pushes.append([v.clone() for v in mine])

    monkeypatch.setattr(collectors, "sync_weights", checked)
    out = tmp_path / "run"
    summary = train(tiny_cfg(out, "collector=ray", "collector.workers=2", "trainer.episodes=3",
                             "eval.every_episodes=0", "checkpoint.every_episodes=0"), out)
    assert summary["episodes"] == 3 and summary["updates"] > 0
    assert summary["frames"] > 0 and summary["frames"] % 16 == 0  # whole batches of frames_per_batch
    rows = (out / "train.csv").read_text().splitlines()
    assert len(rows) == 4 and int(rows[-1].split(",")[1]) <= summary["frames"]
    moved = not all(torch.equal(a, b) for a, b in zip(pushes[0], pushes[-1], strict=True))
    assert len(pushes) >= 2 and moved, "the remote policies follow the learner's updates"
    states = load_checkpoint(out / "checkpoints" / "last.pt")["rng"]["env"]
    assert len(states) == 2 and all(s["torch"] is not None for s in states), "each remote process's own"
    assert states[0]["env"] != states[1]["env"]


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("TBDE_LONG_TESTS") is None, reason="~70 s on 2 cores: TBDE_LONG_TESTS=1")
def test_ray_collectors_repeat_the_local_workers(local_ray, tiny_cfg, tmp_path):
    """The same seed and workers: the same episodes, updates and weights as MultiSyncCollector
    (checkpoints, so the restarts after them, included)."""
    ends = {}
    for backend in ("ray", "local"):
        out = tmp_path / backend
        train(tiny_cfg(out, f"collector={'ray' if backend == 'ray' else 'default'}", "collector.workers=2",
                       "trainer.episodes=6", "eval.every_episodes=0"), out)
        rows = [r.split(",") for r in (out / "train.csv").read_text().splitlines()]
        wall = rows[0].index("wall_s")
        last = load_checkpoint(out / "checkpoints" / "last.pt")
        ends[backend] = ([r[:wall] + r[wall + 1:] for r in rows], last)
    (rows_ray, ray_ckpt), (rows_local, local_ckpt) = ends["ray"], ends["local"]
    assert rows_ray == rows_local and len(rows_ray) == 7
    ray_w, local_w = ray_ckpt["learner"]["loss"], local_ckpt["learner"]["loss"]
    assert all(torch.equal(ray_w[k], local_w[k]) for k in local_w)
