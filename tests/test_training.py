"""MADDPG loss, compact replay, the training loop, checkpoints and the tbde_net method."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import Compose, InitTracker, TransformedEnv

from tbde.envs.torchrl_env import ExplorationEnv
from tbde.methods.episode import run_episode
from tbde.methods.tbde_net import PolicyMethod
from tbde.networks import SkipHead, find_lstm, primer, uses_distances
from tbde.networks.checkpoint_file import CheckpointError, load_checkpoint
from tbde.networks.factory import build_actor_critic
from tbde.objectives import MADDPGLoss, gumbel_softmax_st
from tbde.training.replay import (
    make_replay_buffer,
    mark_segments,
    pack_grid,
    pack_mask,
    unpack_grid,
    unpack_mask,
)
from tbde.training.trainer import Trainer, TrainingError, train
from tbde.world.world import ExplorationWorld

SIZE = 40  # the tiny maps of conftest.py and of the smoke preset


@pytest.fixture
def tiny_models(tiny_cfg):
    """``tiny_models(encoder, memory, share_params, n, distances)``: ((actor, critic), model config)
    of the smoke preset's model for the tiny maps."""

    def make(encoder="transformer", memory="lstm", share_params=False, n=2, distances=False):
        extra = SMALL_EXTENSIONS[:3] if distances else []
        cfg = tiny_cfg(
            "unused", f"model.encoder={encoder}", f"model.memory={memory}",
            f"model.share_params={share_params}", *extra,
        )
        return build_actor_critic(cfg.model, (SIZE, SIZE), n), cfg.model

    return make


@pytest.fixture
def filled_buffer(tiny_maps, tiny_world):
    """``filled_buffer(actor, ...)``: a replay buffer filled by a real rollout of ``actor`` on the
    tiny maps."""

    def make(actor, n_steps=40, seed=0, n=2, slice_len=4, batch=8):
        torch.manual_seed(seed)
        env = ExplorationEnv(tiny_maps, tiny_world(n_robots=n), seed=seed, distances=uses_distances(actor))
        transforms = [InitTracker()]
        if find_lstm(actor) is not None:
            transforms.append(primer(actor, n))
        env = TransformedEnv(env, Compose(*transforms))
        data = env.rollout(n_steps, actor, break_when_any_done=False)
        rb = make_replay_buffer(256, batch, slice_len, (SIZE, SIZE), seed=seed)
        rb.extend(mark_segments(data))
        return rb

    return make


@pytest.fixture
def rollout_batch(filled_buffer):
    """``rollout_batch(actor, **kwargs)``: a (B, T) batch whose slices are all full length (so that
    every term is exercised)."""

    def make(actor, **kwargs):
        rb = filled_buffer(actor, **kwargs)
        for _ in range(50):
            batch = rb.sample()
            if batch["collector", "mask"].all():
                return batch
        raise AssertionError("no full-length batch in 50 samples")

    return make


# ------------------------------------------------------------------ pieces
def test_pack_roundtrip_and_size():
    g = torch.Generator().manual_seed(0)
    grid = torch.tensor([0, 100, 200], dtype=torch.uint8)[torch.randint(0, 3, (3, 2, 37, 41), generator=g)]
    assert torch.equal(unpack_grid(pack_grid(grid), (37, 41)), grid)
    assert pack_grid(grid).shape[-1] == -(-37 * 41 // 4)
    mask = torch.rand(3, 2, 1517, generator=g) < 0.3
    assert torch.equal(unpack_mask(pack_mask(mask), 1517), mask)
    assert pack_mask(mask).shape[-1] == -(-1517 // 8)


def test_pack_keeps_path_lengths_to_half_precision():
    from tbde.training.replay import PackMaps

    d = torch.zeros(2, 40 * 40)
    d[0, [3, 700]] = torch.tensor([17.0, 31.414213])
    td = TensorDict({"agents": TensorDict({"observation": {"target_distance": d}}, batch_size=(2,))})
    packed = PackMaps((40, 40)).inv(td.clone())
    assert packed["agents", "observation", "target_distance"].dtype == torch.float16
    back = PackMaps((40, 40))(packed)["agents", "observation", "target_distance"]
    assert back.dtype == torch.float32 and back[0, 3] == 17.0 and (back[1] == 0).all()
    assert back[0, 700] == pytest.approx(31.414213, abs=0.02)


def test_gumbel_softmax_st_is_a_masked_one_hot_with_gradient():
    logits = torch.randn(50, 30, requires_grad=True)
    mask = torch.rand(50, 30) < 0.2
    mask[:, 0] = True
    a = gumbel_softmax_st(logits, mask, 0.5, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(a.detach().sum(-1), torch.ones(50))
    hard = torch.nn.functional.one_hot(a.detach().argmax(-1), 30).float()
    assert torch.allclose(a.detach(), hard, atol=1e-6)  # the forward value is a one-hot
    assert (a.detach()[~mask] == 0).all()  # only frontier cells
    (a * torch.randn(30)).sum().backward()
    assert logits.grad.abs().sum() > 0
    assert (logits.grad[~mask] == 0).all()


@pytest.mark.slow
def test_replay_slices_stay_in_one_segment(tiny_models, filled_buffer):
    (actor, _), _ = tiny_models()
    rb = filled_buffer(actor, n_steps=60)
    lengths = []
    for _ in range(10):
        batch = rb.sample()
        assert batch.batch_size == (2, 4)
        assert batch["agents", "observation", "local_map"].dtype == torch.uint8
        assert batch["agents", "observation", "local_map"].shape[-2:] == (SIZE, SIZE)
        assert batch["agents", "action_mask"].dtype == torch.bool
        assert ("agents", "logits") not in batch.keys(True)
        assert batch["is_init"][:, 0].all()  # every slice starts from its stored recurrent state
        valid = batch["collector", "mask"]
        for b in range(2):
            steps = batch["metrics", "time_s"][b, valid[b]].reshape(-1)
            assert (steps.diff() > 0).all(), "a slice holds consecutive steps of one episode"
            lengths.append(int(valid[b].sum()))
    assert max(lengths) == 4 and min(lengths) >= 1


def test_memory_per_transition_is_compact():
    """Bytes per stored transition at 222 x 222 with 2 robots (both observations kept)."""
    from tbde.training.replay import PackMaps

    n, h, w = 2, 222, 222
    obs = TensorDict(
        {
            "agents": TensorDict(
                {
                    "observation": {"local_map": torch.zeros(n, h, w, dtype=torch.uint8)},
                    "action_mask": torch.zeros(n, h * w, dtype=torch.bool),
                    "logits": torch.zeros(n, h * w),
                },
                batch_size=(n,),
            ),
            "state": {"global_map": torch.zeros(h, w, dtype=torch.uint8)},
        }
    )
    td = obs.clone()
    td["next"] = obs.exclude(("agents", "logits")).clone()
    packed = PackMaps((h, w)).inv(td)
    # 2 x (2 local maps at 2 bits + 2 masks at 1 bit + the global map): 98.6 kB, vs 493 kB unpacked
    assert packed.bytes() <= 100_000, packed.bytes()
    assert torch.equal(
        PackMaps((h, w))(packed.clone())["next", "agents", "action_mask"], td["next", "agents", "action_mask"]
    )


# ------------------------------------------------------------------ loss
@pytest.mark.parametrize(
    "encoder,memory,share,distances",
    [
        ("transformer", "lstm", False, False),  # the default model: in the quick loop
        pytest.param("transformer", "none", True, False, marks=pytest.mark.slow),
        pytest.param("cnn", "lstm", True, False, marks=pytest.mark.slow),
        pytest.param("cnn", "none", False, False, marks=pytest.mark.slow),
        pytest.param("transformer", "lstm", False, True, marks=pytest.mark.slow),
        pytest.param("cnn", "none", True, True, marks=pytest.mark.slow),
    ],
)
def test_every_combination_trains_one_step(encoder, memory, share, distances, tiny_models, rollout_batch):
    (actor, critic), _ = tiny_models(encoder, memory, share, distances=distances)
    loss = MADDPGLoss(actor, critic)
    batch = rollout_batch(actor)
    out = loss(batch)
    assert torch.isfinite(out["loss_actor"]) and torch.isfinite(out["loss_value"])
    before = {k: v.detach().clone() for k, v in loss.named_parameters()}
    opt = torch.optim.Adam(loss.parameters(), lr=1e-2)
    (out["loss_actor"] + out["loss_value"]).backward()
    opt.step()
    changed = {k for k, v in loss.named_parameters() if not torch.equal(v.detach(), before[k])}
    assert any(k.startswith("actor_network_params") for k in changed)
    assert any(k.startswith("value_network_params") for k in changed)
    if distances:  # the skip conv's weights on the path-length layer are trained too
        assert any("out.weight" in k and k.startswith("actor_network_params") for k in changed)


@pytest.mark.slow
def test_non_acting_agents_are_masked_out(tiny_models, rollout_batch):
    (actor, critic), _ = tiny_models()  # one policy and one critic per robot
    loss = MADDPGLoss(actor, critic)
    batch = rollout_batch(actor)
    batch["agents", "acting"][..., 1, :] = False  # robot 1 never acts in this batch
    out = loss(batch)
    out["loss_actor"].backward()
    grads = {k: v.grad for k, v in loss.actor_network_params.items(True, True)}
    tower1 = [g for k, g in grads.items() if "copies.1" in ".".join(k) or "lstms.1" in ".".join(k)]
    tower0 = [g for k, g in grads.items() if "copies.0" in ".".join(k) or "lstms.0" in ".".join(k)]
    assert tower1 and tower0
    assert all(g is None or g.abs().sum() == 0 for g in tower1), "robot 1 did not act: no actor gradient"
    assert any(g is not None and g.abs().sum() > 0 for g in tower0)
    # its stored action is left out of the joint action the critics see
    other = batch.clone()
    other["agents", "action"][..., 1] = (other["agents", "action"][..., 1] + 7) % (SIZE * SIZE)
    torch.manual_seed(0)
    a = loss(batch)["loss_value"]
    torch.manual_seed(0)
    b = loss(other)["loss_value"]
    assert torch.allclose(a, b)


def _next_q(loss, batch):
    nxt = batch["next"].clone(False)
    nxt["is_init"] = batch["is_init"]
    out = loss._actor_logits(nxt, loss.target_actor_network_params, greedy=True)
    a = torch.where(nxt["agents", "acting"].squeeze(-1), out["agents", "action"], -1)
    return loss._critic(nxt, a, loss.target_value_network_params)


@pytest.mark.slow
def test_targets_td0_and_td_lambda(tiny_models, rollout_batch):
    (actor, critic), _ = tiny_models()
    td0 = MADDPGLoss(actor, critic, gamma=0.9, reward_scale=1.0)
    lam1 = MADDPGLoss(actor, critic, gamma=0.9, value_estimator="td_lambda", lmbda=1.0, reward_scale=1.0)
    half = MADDPGLoss(actor, critic, gamma=0.9, reward_scale=0.5)
    half.load_state_dict(td0.state_dict(), strict=False)
    lam1.load_state_dict(td0.state_dict(), strict=False)
    batch = rollout_batch(actor, n_steps=60)
    with torch.no_grad():
        target, _ = td0._target(batch.clone())
        q = _next_q(td0, batch)
        ret, _ = lam1._target(batch.clone())
        scaled, _ = half._target(batch)
    r = batch["next", "agents", "reward"]
    alive = 1 - batch["next", "terminated"].unsqueeze(-2).float()
    assert torch.allclose(target, r + 0.9 * alive * q, atol=1e-5)
    assert torch.allclose(scaled, 0.5 * r + 0.9 * alive * q, atol=1e-5)
    # lambda = 1: discounted rewards to the slice end, bootstrapped there only
    expect = r[:, -1] + 0.9 * alive[:, -1] * q[:, -1]
    assert torch.allclose(ret[:, -1], expect, atol=1e-4)
    for t in range(batch.shape[1] - 2, -1, -1):
        expect = r[:, t] + 0.9 * alive[:, t] * expect
        assert torch.allclose(ret[:, t], expect, atol=1e-4)


# ------------------------------------------------------------------ training runs
SMALL_EXTENSIONS = ["model.distances=true", "model.head.skip=true", "model.critic.linear_travel=true",
                    "algo.discount=time"]


@pytest.mark.slow
@pytest.mark.parametrize("extensions", [[], SMALL_EXTENSIONS])
def test_tiny_run_end_to_end(tmp_path, extensions, tiny_cfg):
    out = tmp_path / "run"
    before = torch.get_num_threads()
    torch.set_num_threads(3)
    summary = train(tiny_cfg(out, *extensions, "trainer.torch_threads=1"), out)
    assert torch.get_num_threads() == 3  # the caller's thread count is given back
    torch.set_num_threads(before)
    assert summary["episodes"] == 4 and summary["updates"] > 0
    rows = (out / "train.csv").read_text().splitlines()
    assert len(rows) == 5
    header = rows[0].split(",")
    last = dict(zip(header, rows[-1].split(","), strict=True))
    assert np.isfinite(float(last["loss_actor"])) and np.isfinite(float(last["loss_value"]))
    assert len((out / "eval.csv").read_text().splitlines()) == 4  # before training, after episodes 2 and 4
    for name in ("last.pt", "best.pt", "ep0000002.pt", "ep0000004.pt"):
        assert (out / "checkpoints" / name).is_file()
    assert (out / "learning_curve.png").stat().st_size > 1000
    ckpt = load_checkpoint(out / "checkpoints" / "last.pt")
    first = load_checkpoint(out / "checkpoints" / "ep0000002.pt")
    k = next(k for k in ckpt["actor"] if k.endswith("weight"))
    assert not torch.equal(ckpt["actor"][k], first["actor"][k]), "parameters must change while training"
    travel = [v for k, v in ckpt["learner"]["loss"].items()
              if k.startswith("value_network_params") and "linear_travel" in k]
    assert len(travel) == (2 if extensions else 0)  # one per robot's critic
    assert all((w != 0).any() for w in travel), "the linear travel weights start at 0 and must learn"


@pytest.mark.slow
def test_resume_and_mismatch_errors(tmp_path, tiny_cfg):
    out = tmp_path / "run"
    train(tiny_cfg(out, "trainer.episodes=2", "checkpoint.replay_buffer=true"), out)
    last = out / "checkpoints" / "last.pt"
    with pytest.raises(ValueError, match="already holds a run"):
        Trainer(tiny_cfg(out, "trainer.episodes=4"), out)
    bad = [
        ("env.n_robots=3", "team size"),
        ("model.d_model=32", "model.d_model"),
        ("map_size=48", "map shape"),
        ("model.memory=none", "model.memory"),
    ]
    for override, words in bad:
        with pytest.raises(CheckpointError, match=words):
            Trainer(tiny_cfg(tmp_path / "other", override, f"resume={last}"), tmp_path / "other")
    mtime = last.stat().st_mtime
    summary = train(tiny_cfg(tmp_path / "more", "trainer.episodes=4", f"resume={last}"), tmp_path / "more")
    assert summary["episodes"] == 4
    assert last.stat().st_mtime == mtime, "resuming elsewhere must not touch the checkpoint"
    resumed = load_checkpoint(tmp_path / "more" / "checkpoints" / "last.pt")
    assert resumed["counters"]["updates"] > load_checkpoint(last)["counters"]["updates"]


@pytest.mark.slow
def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch, tiny_cfg):
    out = tmp_path / "run"
    calls = {"n": 0}
    forward = MADDPGLoss.forward

    def poisoned(self, td):
        res = forward(self, td)
        calls["n"] += 1
        if calls["n"] > 5:
            res["loss_value"] = res["loss_value"] * float("nan")
        return res

    monkeypatch.setattr(MADDPGLoss, "forward", poisoned)
    with pytest.raises(TrainingError, match="loss_value is nan"):
        train(tiny_cfg(out, "trainer.episodes=50", "checkpoint.every_episodes=1", "eval.every_episodes=0"),
              out)
    kept = sorted((out / "checkpoints").glob("ep*.pt"))
    assert kept and (out / "checkpoints" / "last.pt").samefile(kept[-1]), "last.pt: the newest one"
    good = load_checkpoint(kept[-1])
    assert all(torch.isfinite(v).all() for v in good["actor"].values() if v.is_floating_point())


@pytest.mark.slow
def test_wandb_offline_writes_locally(tmp_path, monkeypatch, tiny_cfg):
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    out = tmp_path / "run"
    train(
        tiny_cfg(
            out,
            "trainer.episodes=2",
            "logger.backend=wandb",
            "logger.mode=offline",
            "eval.every_episodes=0",
            "checkpoint.every_episodes=0",
        ),
        out,
    )
    runs = list((out / "wandb").glob("offline-run-*"))
    assert runs and any(p.suffix == ".wandb" for p in runs[0].iterdir())


@pytest.mark.slow
def test_same_seed_repeats_the_run(tmp_path, tiny_cfg):
    """Episodes, losses and Q values repeat exactly (only the wall-clock column differs)."""
    tables = []
    for name in ("a", "b"):
        out = tmp_path / name
        train(tiny_cfg(out, *SMALL_EXTENSIONS), out)
        rows = [r.split(",") for r in (out / "train.csv").read_text().splitlines()]
        wall = rows[0].index("wall_s")
        tables.append([r[:wall] + r[wall + 1 :] for r in rows])
    assert tables[0] == tables[1] and len(tables[0]) == 5


def test_small_preset_builds_with_its_extensions(compose_cfg):
    cfg = compose_cfg("train", "preset=cpu_small")
    actor, critic = build_actor_critic(cfg.model, (cfg.map_size,) * 2, cfg.env.n_robots)
    assert uses_distances(actor) and any(isinstance(m, SkipHead) for m in actor.modules())
    assert ("agents", "observation", "target_distance") in critic.in_keys
    assert ("state", "goal_distance") in critic.in_keys
    assert cfg.algo.discount == "time"


@pytest.mark.slow
def test_bad_training_config_is_named(tiny_cfg):
    with pytest.raises(ValueError, match="algo.slice_len"):
        Trainer(tiny_cfg("unused", "algo.slice_len=3"), pathlib.Path("unused"))
    with pytest.raises(ValueError, match="model.encoder"):
        Trainer(tiny_cfg("unused", "model.encoder=mlp"), pathlib.Path("unused"))
    with pytest.raises(ValueError, match="model.head.skip_distance_scale"):
        Trainer(tiny_cfg("unused", "model.head.skip_distance_scale=0"), pathlib.Path("unused"))
    with pytest.raises(Exception, match="nonexistent"):
        tiny_cfg("unused", "algo.nonexistent=1")


# ------------------------------------------------------------------ the learned method
@pytest.mark.parametrize("distances", [False, True])
def test_policy_method_replays_the_env_episode(distances, tiny_models, tiny_map, tiny_world):
    """Driving the world with PolicyMethod takes the same decisions as the env + actor."""
    (actor, _), _ = tiny_models(distances=distances)
    grid = tiny_map(3)
    cfg = tiny_world(n_robots=2)
    env = TransformedEnv(ExplorationEnv(grid, cfg, seed=5, distances=distances),
                         Compose(InitTracker(), primer(actor, 2)))
    from tensordict.nn import InteractionType, set_interaction_type

    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        td = env.rollout(1000, actor)
    world_seed = env.base_env.world._seed
    env_metrics = env.base_env.world.metrics()
    method = PolicyMethod.from_policy(actor, 2, (SIZE, SIZE))
    m = run_episode(ExplorationWorld(grid, cfg), method, seed=world_seed)
    assert m.decisions == env_metrics.decisions == int(td["next", "metrics", "decisions"][-1])
    assert m.time_s == pytest.approx(env_metrics.time_s)


@pytest.mark.slow
def test_tbde_net_in_tbde_eval(tmp_path, tiny_cfg, tiny_world):
    out = tmp_path / "run"
    train(tiny_cfg(out, "trainer.episodes=2", "eval.every_episodes=0"), out)
    ckpt = out / "checkpoints" / "last.pt"
    from tbde.evaluation import Sweep, SweepError, random_maps, run_sweep

    def sweep(teams):
        return Sweep(
            methods=("tbde_net", "nearest_frontier"),
            team_sizes=teams,
            comm_ranges_m=(5.0,),
            maps=random_maps(2, 500, SIZE),
            runs=1,
            world=tiny_world(),
            method_params={"tbde_net": {"checkpoint": str(ckpt)}},
        )

    rows = run_sweep(sweep((2,)), tmp_path / "eval", workers=1, progress=False)
    assert sorted(r["method"] for r in rows) == ["nearest_frontier"] * 2 + ["tbde_net"] * 2
    with pytest.raises(SweepError, match="trained for 2 robots"):
        sweep((2, 3)).check()
    with pytest.raises(ValueError, match="does not exist"):
        PolicyMethod(checkpoint=str(tmp_path / "missing.pt"))


@pytest.mark.slow
def test_multisync_collector_workers(tmp_path, tiny_cfg):
    out = tmp_path / "run"
    summary = train(
        tiny_cfg(
            out, "trainer.episodes=3", "collector.workers=2", "eval.every_episodes=0",
            "checkpoint.every_episodes=0",
        ),
        out,
    )
    assert summary["episodes"] == 3 and summary["updates"] > 0
    assert (out / "checkpoints" / "last.pt").is_file()


@pytest.mark.slow
def test_unknown_config_group_option_is_named(tiny_cfg):
    with pytest.raises(Exception, match="nonexistent"):
        tiny_cfg("unused", "model=nonexistent")


def test_the_learner_uses_one_thread_per_free_core(tiny_cfg, tmp_path, monkeypatch):
    import os

    from tbde.training.trainer import learner_threads

    cfg = tiny_cfg(tmp_path / "unused")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(2)), raising=False)
    assert learner_threads(cfg) == 1  # 2 cores: one for the learner, one for the rest of the machine
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)))
    assert learner_threads(cfg) == 15
    cfg.collector.workers = 3  # 3 collector processes and the learner share the cores
    assert learner_threads(cfg) == 3
    cfg.trainer.torch_threads = 6
    assert learner_threads(cfg) == 6
