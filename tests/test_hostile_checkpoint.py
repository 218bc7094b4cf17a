"""Reading a checkpoint never runs code from it (issue 20): every path that loads one refuses a hostile
pickle by name, before anything in it is built."""

from __future__ import annotations

import os
import pathlib
import pickle

import pytest
import torch

import tbde
from tbde.methods import make_method
from tbde.networks.checkpoint_file import FORMAT, CheckpointError, load_checkpoint, load_policy
from tbde.planner import ExplorationPlanner
from tbde.training.run_checkpoint import resolve_resume


class _Hostile:
    """Unpickling this runs ``touch <marker>``: what an attacker's .pt does."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture
def hostile(tmp_path):
    marker = tmp_path / "PWNED"
    zipped = tmp_path / "zipped.pt"  # torch.save's own format, as a real checkpoint
    torch.save({"format": FORMAT, "model": {}, "actor": _Hostile(marker)}, zipped)
    bare = tmp_path / "bare.pt"  # a plain pickle, which torch.load also reads
    bare.write_bytes(pickle.dumps({"format": FORMAT, "x": _Hostile(marker)}))
    return marker, zipped, bare


def test_a_hostile_checkpoint_is_refused_by_name_and_runs_nothing(hostile):
    marker, zipped, bare = hostile
    with pytest.raises(CheckpointError, match=r"refused.*posix\.system|refused.*os\.system"):
        load_checkpoint(zipped)
    with pytest.raises(CheckpointError, match="not a TBDE checkpoint"):
        load_checkpoint(bare)
    assert not marker.exists()


@pytest.mark.parametrize("which", ["zipped", "bare"])
def test_every_loader_refuses_it(hostile, which):
    marker, zipped, bare = hostile
    path = {"zipped": zipped, "bare": bare}[which]
    with pytest.raises(CheckpointError):
        load_policy(path)
    for method in ("tbde_net", "dme_drl"):  # tbde-eval / tbde-explore / tbde-sim checkpoint=
        with pytest.raises(CheckpointError):
            make_method(method, checkpoint=str(path))
    with pytest.raises(CheckpointError):  # the planner API
        ExplorationPlanner("tbde_net", 2, method_params={"checkpoint": str(path)})
    assert resolve_resume(str(path)) == path  # resume= then loads it through load_checkpoint
    with pytest.raises(CheckpointError):
        load_checkpoint(resolve_resume(str(path)))
    assert not marker.exists()


def test_a_training_checkpoint_is_plain_data(tmp_path):
    """What the trainer saves loads with weights_only=True (nothing but tensors and plain data)."""
    from tbde.methods import NearestFrontier
    from tbde.methods.episode import run_episode
    from tbde.training.held_out import metrics_from_state, metrics_state
    from tbde.world import ExplorationWorld, random_map
    from tbde.world.config import WorldConfig

    m = run_episode(ExplorationWorld(random_map(1, size=40), WorldConfig(sensor_range_m=1.5)),
                    NearestFrontier(), seed=0)
    path = tmp_path / "c.pt"
    torch.save({"nf": metrics_state([m])}, path)
    back = metrics_from_state(torch.load(path, weights_only=True)["nf"])[0]
    assert back.time_s == m.time_s and back.robot_distance_m == m.robot_distance_m
    assert (back.progress_coverage == m.progress_coverage).all()


def test_a_folder_or_a_cut_file_is_named(tmp_path):
    with pytest.raises(CheckpointError, match="is a folder"):
        load_checkpoint(tmp_path)
    data = (pathlib.Path(tbde.__file__).parent / "checkpoints" / "dme_drl_paper.pt").read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cut short"):
        load_checkpoint(cut)
