"""Objectives as plug-ins (issue 21 §3): an objective is registered once, by name, with its config and its
learner, and the Hydra group, the config's validation and the trainer all find it there; each learner and
the trainer's other state objects round-trip through a weights_only checkpoint; checkpoints and run
folders written before (flat learner parts, MADDPG's settings under ``trainer``) still resume exactly."""

from __future__ import annotations

import copy
import csv
import dataclasses
import pathlib
import shutil
import sys

import pytest
import torch
from hydra.core.config_store import ConfigStore
from torchrl.envs import InitTracker, TransformedEnv

from tbde.envs.torchrl_env import ExplorationEnv
from tbde.networks.checkpoint_file import load_checkpoint, save_checkpoint
from tbde.networks.config import CandidatesConfig
from tbde.objectives.config import AlgoConfig, MADDPGConfig
from tbde.training import registry
from tbde.training.config import upgrade_config
from tbde.training.learners import Learner
from tbde.training.trainer import Trainer, train

ROOT = pathlib.Path(__file__).resolve().parents[1]


@dataclasses.dataclass
class ToyConfig(AlgoConfig):
    """A stand-in objective: it learns nothing and counts what it is given."""

    name: str = "toy"
    every: int = 1  # an update round after every this many batches


class ToyLearner(Learner):
    def __init__(self, cfg, actor, map_shape, device):
        super().__init__(cfg, actor, map_shape, device)
        self.frames = self.batches = 0

    def extend(self, batch) -> None:
        self.frames += batch.numel()
        self.batches += 1

    def ready(self) -> bool:
        return self.batches % self.cfg.algo.every == 0

    def update_round(self) -> dict:
        self.updates += 1
        return {"loss_actor": float(self.frames), "loss_value": 0.0}

    def state_dict(self, data: bool = True) -> dict:
        return {"frames": self.frames, "batches": self.batches}

    def load_state_dict(self, state: dict) -> None:
        self.frames, self.batches = state["frames"], state["batches"]


@pytest.fixture
def toy_objective():
    """``toy`` registered (and in Hydra's algo group) for one test; gone afterwards."""
    from tbde.cli.configs import register

    registry.register_objective("toy", ToyConfig, ToyLearner)
    register()  # the algo group from the registry, as at import
    yield
    registry.OBJECTIVES.pop("toy")
    ConfigStore.instance().repo["algo"].pop("toy.yaml")


def _rows(path):
    return list(csv.DictReader(open(path, newline="")))


@pytest.mark.slow
def test_a_registered_objective_is_composed_validated_and_trained(toy_objective, tiny_cfg, tmp_path):
    out = tmp_path / "run"
    cfg = tiny_cfg(out, "algo=toy", "algo.every=2", "trainer.episodes=2", "eval.every_episodes=0")
    assert isinstance(cfg.algo, ToyConfig) and cfg.algo.every == 2
    out.mkdir()
    trainer = Trainer(cfg, out)
    assert type(trainer.learner) is ToyLearner  # no other file knows of it
    summary = trainer.run()
    trainer.log.close()
    frames, batches = trainer.learner.frames, trainer.learner.batches
    assert frames == summary["frames"] > 0 and summary["updates"] == batches // 2
    assert float(_rows(out / "train.csv")[-1]["loss_actor"]) <= frames
    saved = load_checkpoint(out / "checkpoints" / "last.pt")["learner"]
    assert saved == {"frames": frames, "batches": batches}
    (tmp_path / "more").mkdir()
    resumed = Trainer(tiny_cfg(tmp_path / "more", "algo=toy", "algo.every=2", "trainer.episodes=3",
                               f"resume={out}"), tmp_path / "more")
    assert (resumed.learner.frames, resumed.learner.batches) == (frames, batches)
    resumed.log.close()


def test_registering_is_checked_and_an_unregistered_config_is_refused(toy_objective):
    with pytest.raises(ValueError, match="registered already"):
        registry.register_objective("toy", ToyConfig, ToyLearner)
    with pytest.raises(TypeError, match="AlgoConfig subclass"):
        registry.register_objective("other", dict, ToyLearner)
    with pytest.raises(TypeError, match="Learner subclass"):
        registry.register_objective("other", ToyConfig, object)
    with pytest.raises(ValueError, match="name defaults to 'toy'"):
        registry.register_objective("other", ToyConfig, ToyLearner)
    assert sorted(registry.OBJECTIVES) == ["maddpg", "ppo", "toy"]
    with pytest.raises(ValueError, match=r"algo.name must be one of \['maddpg', 'ppo', 'toy'\]"):
        registry.objective("sac")
    with pytest.raises(ValueError, match="takes a MADDPGConfig, got AlgoConfig"):
        registry.objective_of(AlgoConfig(name="maddpg"))  # the base alone is no objective
    assert registry.objective_of(MADDPGConfig()).learner.__name__ == "MADDPGLearner"


def test_ppo_builds_no_q_critic(tiny_cfg, tmp_path, monkeypatch):
    from tbde.networks.candidate_ranker import CandidateValue
    from tbde.training import learners

    def no_q(*args, **kwargs):
        raise AssertionError("the Q critic was built")

    monkeypatch.setattr(learners, "build_critic", no_q)
    trainer = Trainer(tiny_cfg(tmp_path, "model=tbde_candidates", "algo=ppo"), tmp_path)
    trainer.log.close()
    assert isinstance(trainer.learner.loss.critic_network.module, CandidateValue)  # PPO's V
    assert not hasattr(trainer, "critic")
    (tmp_path / "m").mkdir()
    with pytest.raises(AssertionError, match="the Q critic was built"):  # MADDPG's is its own
        Trainer(tiny_cfg(tmp_path / "m", "model=tbde_candidates"), tmp_path / "m")


@pytest.mark.slow
def test_the_maddpg_learner_round_trips_a_weights_only_file(tiny_cfg, tiny_maps, tiny_world, tmp_path):
    """Weights, Adam states, the replay and its sampler's generator: the next samples are the same."""
    cfg = tiny_cfg(tmp_path, "model.memory=none")
    a = Trainer(cfg, tmp_path).learner
    env = TransformedEnv(ExplorationEnv(tiny_maps, tiny_world(n_robots=2), seed=0, turns=True), InitTracker())
    a.extend(env.rollout(24, a.actor, break_when_any_done=False))
    a.replay.sample()  # the generator has moved on from its seed
    path = tmp_path / "learner.pt"
    torch.save(a.state_dict(), path)
    (tmp_path / "b").mkdir()
    b = Trainer(tiny_cfg(tmp_path / "b", "model.memory=none"), tmp_path / "b").learner
    b.load_state_dict(torch.load(path, weights_only=True))
    assert len(b.replay) == len(a.replay) == 24
    assert all(torch.equal(a.loss.state_dict()[k], v) for k, v in b.loss.state_dict().items())
    for _ in range(3):
        x, y = a.replay.sample(), b.replay.sample()
        assert torch.equal(x["index"], y["index"])
        assert torch.equal(x["agents", "action"], y["agents", "action"])
    small = a.state_dict(data=False)
    assert "replay" not in small and "sampler_rng" in small


def _as_before(ckpt: dict) -> dict:
    """A checkpoint as the code before the state objects wrote it: the learner's parts, the baselines'
    episodes and the sampler's state flat; MADDPG's settings under trainer; every model key."""
    old = copy.deepcopy(ckpt)
    learner = old.pop("learner")
    old.update(loss=learner["loss"], optim=learner["optim"])
    if "replay" in learner:
        old["replay"] = learner["replay"]
    old["rng"]["replay"] = learner["sampler_rng"]
    held = old.pop("held_out")
    old.update(nf_eval=held["nearest"], rf_eval=held["random"])
    for key in ("batch_size", "slice_len", "slice_sampling", "buffer_size", "warmup_transitions",
                "updates_per_batch"):
        old["config"]["trainer"][key] = old["config"]["algo"].pop(key)
    model = {"candidates": 32, "sectors": 8, **old["model"]}  # the one ModelConfig had every model's keys
    old["model"] = old["config"]["model"] = model
    return old


@pytest.mark.slow
def test_a_run_folder_of_before_resumes_exactly(tiny_cfg, tmp_path, monkeypatch):
    """``tbde-train resume=<folder>`` of a run whose checkpoint has the layout of before ends as the
    same run resumed from today's checkpoint (a real one of before was checked the same way by hand)."""
    from tbde.cli import train as cli_train
    from tbde.training.state import worker_states

    first = tmp_path / "first"
    train(tiny_cfg(first, "trainer.episodes=2", "eval.every_episodes=0"), first)
    old = tmp_path / "old"
    shutil.copytree(first, old)
    last = old / "checkpoints" / "last.pt"
    before = _as_before(load_checkpoint(last))
    last.unlink()  # a hard link to ep0000002.pt: write a new file, not that one
    save_checkpoint(last, {k: v for k, v in before.items() if k != "format"})
    assert worker_states(before["rng"]["env"]) == before["rng"]["env"]
    monkeypatch.chdir(tmp_path)
    for folder in (first, old):
        monkeypatch.setattr(sys, "argv", ["tbde-train", f"resume={folder}", "trainer.episodes=4"])
        try:
            cli_train.main()
        except SystemExit as end:
            assert not end.code, f"resume={folder} was refused"
    rows = [[{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(f / "train.csv")]
            for f in (first, old)]
    assert rows[0] == rows[1] and len(rows[0]) == 4
    a, b = (load_checkpoint(f / "checkpoints" / "last.pt") for f in (first, old))
    assert a["counters"]["updates"] == b["counters"]["updates"] > 0
    assert all(torch.equal(v, b["learner"]["loss"][k]) for k, v in a["learner"]["loss"].items())
    assert b["config"]["algo"]["batch_size"] == 8 and "batch_size" not in b["config"]["trainer"]


def test_the_shipped_run_configs_upgrade():
    """The shipped checkpoints' run configs (MADDPG and PPO, from before) in today's layout."""
    dme = load_checkpoint(ROOT / "tbde" / "checkpoints" / "dme_drl_paper.pt")["config"]
    ppo = load_checkpoint(ROOT / "tbde" / "checkpoints" / "tbde_candidates_paper.pt")["config"]
    up = upgrade_config(dme)
    assert [up["algo"][k] for k in ("batch_size", "buffer_size", "warmup_transitions")] == [32, 5000, 256]
    assert "batch_size" not in up["trainer"] and "head" not in up["model"] and up["model"]["sectors"] == 8
    assert dme["trainer"]["batch_size"] == 32, "the saved dict is left as it was"
    up = upgrade_config(ppo)
    assert "batch_size" not in up["trainer"] and "batch_size" not in up["algo"]  # PPO never read them
    assert set(up["model"]) == {f.name for f in dataclasses.fields(CandidatesConfig)}
    assert upgrade_config(up) == up
