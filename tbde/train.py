"""`tbde-train`: TBDE-Net trained with MADDPG on the exploration env (paper 4.3; Hydra entry point).

One readable loop: a TorchRL collector plays episodes on the fixed training maps with the
stochastic policy; batches go into the compact trajectory replay buffer (``tbde.replay``);
``updates_per_batch`` MADDPG updates (``tbde.objectives.MADDPGLoss``) follow, each with a
``SoftUpdate`` of the targets; every ``eval.every_episodes`` the greedy policy explores the
held-out maps against nearest frontier.

Run folder: ``train.csv`` (one row per episode), ``eval.csv``, ``learning_curve.png``,
``checkpoints/`` (``ep<N>.pt`` every ``checkpoint.every_episodes``, ``best.pt`` for the best
evaluation, ``last.pt`` at the end), ``config.yaml`` and ``wandb/`` (offline).
"""

from __future__ import annotations

import csv
import math
import pathlib
import random
import sys
import time
from collections import deque

import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv
from torchrl.objectives import SoftUpdate

from tbde.checkpoint import CheckpointError, check_compatible, load_checkpoint, save_checkpoint
from tbde.envs.config import WorldConfig
from tbde.envs.exploration_env import ExplorationEnv
from tbde.envs.maps import random_map
from tbde.envs.world import ExplorationWorld
from tbde.episode import run_episode
from tbde.learned import PolicyMethod
from tbde.methods import NearestFrontier, RandomFrontier
from tbde.modules import primer
from tbde.modules.factory import build_actor_critic
from tbde.objectives import MADDPGLoss
from tbde.replay import make_replay_buffer, mark_segments

CONFIG_DIR = str(pathlib.Path(__file__).resolve().parents[1] / "configs")
AGENTS = "agents"
EPISODE_REWARD = (AGENTS, "episode_reward")
TRAIN_COLUMNS = [
    "episode",
    "frames",
    "updates",
    "wall_s",
    "return",
    "time_s",
    "distance_m",
    "coverage",
    "decisions",
    "completed",
    "loss_actor",
    "loss_value",
    "q_mean",
]
EVAL_COLUMNS = [
    "episode",
    "updates",
    "wall_s",
    "time_s",
    "nf_time_s",
    "rf_time_s",
    "time_ratio",
    "distance_m",
    "coverage",
    "completed",
]


class TrainingError(RuntimeError):
    """The run cannot go on (a non-finite loss, a bad config)."""


# ------------------------------------------------------------------ config
def check_config(cfg: DictConfig) -> None:
    """Ranges of the training settings; names the field and what is allowed."""

    def need(ok: bool, field: str, allowed: str, value) -> None:
        if not ok:
            raise ValueError(f"{field} must be {allowed}, got {value!r}")

    a, c = cfg.algo, cfg.collector
    need(int(cfg.map_size) >= 16, "map_size", ">= 16", cfg.map_size)
    need(int(cfg.train_maps.count) >= 1, "train_maps.count", ">= 1", cfg.train_maps.count)
    need(int(cfg.episodes) >= 1, "episodes", ">= 1", cfg.episodes)
    need(cfg.max_minutes is None or float(cfg.max_minutes) > 0, "max_minutes", "> 0 or null", cfg.max_minutes)
    need(int(cfg.eval.every_episodes) >= 0, "eval.every_episodes", ">= 0 (0: never)", cfg.eval.every_episodes)
    need(int(cfg.eval.n_maps) >= 1, "eval.n_maps", ">= 1", cfg.eval.n_maps)
    need(
        int(cfg.checkpoint.every_episodes) >= 0,
        "checkpoint.every_episodes",
        ">= 0 (0: only at the end)",
        cfg.checkpoint.every_episodes,
    )
    need(int(cfg.checkpoint.keep) >= 1, "checkpoint.keep", ">= 1", cfg.checkpoint.keep)
    for key in ("lr_actor", "lr_critic"):
        need(float(a[key]) > 0, f"algo.{key}", "> 0", a[key])
    need(int(a.batch_size) >= 1, "algo.batch_size", ">= 1", a.batch_size)
    need(
        1 <= int(a.slice_len) <= int(a.batch_size) and int(a.batch_size) % int(a.slice_len) == 0,
        "algo.slice_len",
        f"a divisor of algo.batch_size ({a.batch_size})",
        a.slice_len,
    )
    need(
        int(a.buffer_size) >= int(a.batch_size),
        "algo.buffer_size",
        f">= algo.batch_size ({a.batch_size})",
        a.buffer_size,
    )
    need(0.0 < float(a.tau) <= 1.0, "algo.tau", "in (0, 1]", a.tau)
    need(a.grad_clip is None or float(a.grad_clip) > 0, "algo.grad_clip", "> 0 or null", a.grad_clip)
    need(float(a.reward_scale) > 0, "algo.reward_scale", "> 0", a.reward_scale)
    need(int(a.warmup_transitions) >= 0, "algo.warmup_transitions", ">= 0", a.warmup_transitions)
    need(int(a.updates_per_batch) >= 0, "algo.updates_per_batch", ">= 0", a.updates_per_batch)
    need(int(c.frames_per_batch) >= 1, "collector.frames_per_batch", ">= 1", c.frames_per_batch)
    need(int(c.workers) >= 1, "collector.workers", ">= 1", c.workers)
    need(
        int(c.frames_per_batch) % int(c.workers) == 0,
        "collector.frames_per_batch",
        f"a multiple of collector.workers ({c.workers})",
        c.frames_per_batch,
    )
    need(cfg.logger.backend in ("wandb", "csv"), "logger.backend", "'wandb' or 'csv'", cfg.logger.backend)


def world_config(cfg: DictConfig) -> WorldConfig:
    return WorldConfig.from_dict(OmegaConf.to_container(cfg.env, resolve=True))


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} was asked for but CUDA is not available (use device=cpu or auto)")
    return dev


# ------------------------------------------------------------------ logging
class RunLog:
    """train.csv / eval.csv in the run folder, and wandb (offline by default) with the same metrics."""

    def __init__(self, out: pathlib.Path, cfg: DictConfig, resume_episode: int | None):
        self.out = out
        self.files = {"train": out / "train.csv", "eval": out / "eval.csv"}
        columns = {"train": TRAIN_COLUMNS, "eval": EVAL_COLUMNS}
        for kind, path in self.files.items():
            if resume_episode is not None and path.exists():
                keep = [r for r in _read_csv(path) if int(float(r["episode"])) <= resume_episode]
                _write_csv(path, columns[kind], keep)  # drop rows past the checkpoint: they are redone
            elif not path.exists():
                _write_csv(path, columns[kind], [])
        self.columns = columns
        self.wandb = None
        if cfg.logger.backend == "wandb":
            import wandb

            self.wandb = wandb.init(
                project=str(cfg.logger.project),
                mode=str(cfg.logger.mode),
                dir=str(out),
                config=OmegaConf.to_container(cfg, resolve=True),
                reinit="finish_previous",
            )

    def write(self, kind: str, row: dict) -> None:
        with open(self.files[kind], "a", newline="") as f:
            csv.DictWriter(f, self.columns[kind]).writerow({k: row.get(k, "") for k in self.columns[kind]})
        if self.wandb is not None:
            self.wandb.log(
                {f"{kind}/{k}": v for k, v in row.items() if k != "episode" and v != ""},
                step=int(row["episode"]),
            )

    def close(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()


def _read_csv(path: pathlib.Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _write_csv(path: pathlib.Path, columns: list[str], rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerows(rows)


def plot_learning_curve(out: pathlib.Path) -> pathlib.Path | None:
    """learning_curve.png: episode return and exploration time (moving averages), greedy eval vs NF."""
    train = _read_csv(out / "train.csv") if (out / "train.csv").exists() else []
    if not train:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev = _read_csv(out / "eval.csv") if (out / "eval.csv").exists() else []
    ep = np.array([float(r["episode"]) for r in train])
    k = max(1, min(50, len(train) // 10))

    def smooth(x):
        x = np.asarray(x, dtype=float)
        return np.convolve(x, np.ones(k) / k, mode="valid") if len(x) >= k else x

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(ep[k - 1 :] if len(ep) >= k else ep, smooth([float(r["return"]) for r in train]))
    axes[0].set(xlabel="episode", ylabel=f"team return (mean of {k})", title="Training reward")
    axes[1].plot(
        ep[k - 1 :] if len(ep) >= k else ep,
        smooth([float(r["time_s"]) for r in train]),
        label=f"training episodes (sampled actions, mean of {k})",
        alpha=0.7,
    )
    if ev:
        e = [float(r["episode"]) for r in ev]
        axes[1].plot(e, [float(r["time_s"]) for r in ev], "o-", label="greedy policy, held-out maps")
        axes[1].plot(e, [float(r["nf_time_s"]) for r in ev], "k--", label="nearest frontier, held-out maps")
        if ev[0].get("rf_time_s"):
            axes[1].plot(
                e,
                [float(r["rf_time_s"]) for r in ev],
                ":",
                color="grey",
                label="random frontier, held-out maps",
            )
    axes[1].set(xlabel="episode", ylabel="exploration time (s)", title="Exploration time")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ trainer
class Trainer:
    """Everything a run holds; ``run()`` trains until ``episodes`` or ``max_minutes``."""

    def __init__(self, cfg: DictConfig, out: pathlib.Path):
        check_config(cfg)
        self.cfg, self.out = cfg, out
        self.world_cfg = world_config(cfg)
        self.device = resolve_device(str(cfg.device))
        self.n = self.world_cfg.n_robots
        size = int(cfg.map_size)
        self.map_shape = (size, size)
        self.model_cfg = OmegaConf.to_container(cfg.model, resolve=True)
        ckpt = None
        if cfg.resume:
            ckpt = load_checkpoint(cfg.resume)
            check_compatible(ckpt, self.model_cfg, self.n, self.map_shape, source=f"checkpoint {cfg.resume}")
        elif (out / "train.csv").exists() and _read_csv(out / "train.csv"):
            raise ValueError(
                f"run folder {str(out)!r} already holds a run (train.csv); pass "
                f"resume={out / 'checkpoints' / 'last.pt'} to continue it, or choose another out="
            )
        seed = int(cfg.seed)
        random.seed(seed)
        torch.manual_seed(seed)

        self.train_maps = [
            random_map(int(cfg.train_maps.seed) + k, size=size) for k in range(int(cfg.train_maps.count))
        ]
        self.eval_maps = [
            random_map(int(cfg.eval.map_seed) + k, size=size) for k in range(int(cfg.eval.n_maps))
        ]
        self.actor, self.critic = build_actor_critic(self.model_cfg, self.map_shape, self.n)
        self.actor.to(self.device)
        self.critic.to(self.device)
        a = cfg.algo
        self.loss = MADDPGLoss(
            self.actor,
            self.critic,
            gamma=float(a.gamma),
            gumbel_tau=float(a.gumbel_tau),
            logit_reg=float(a.logit_reg),
            discount=str(a.discount),
            loss_function=str(a.loss_function),
            value_estimator=str(a.value_estimator),
            lmbda=float(a.lmbda),
        )
        self.updater = SoftUpdate(self.loss, tau=float(a.tau))
        self.opt_actor = torch.optim.Adam(
            list(self.loss.actor_network_params.values(True, True)), lr=float(a.lr_actor)
        )
        self.opt_critic = torch.optim.Adam(
            list(self.loss.value_network_params.values(True, True)), lr=float(a.lr_critic)
        )
        self.replay = make_replay_buffer(
            int(a.buffer_size), int(a.batch_size), int(a.slice_len), self.map_shape, seed=seed + 1
        )
        self._replay_rng = getattr(self.replay, "_rng", None)  # the sampler's torch.Generator
        self.counters = {"episodes": 0, "frames": 0, "updates": 0, "wall_s": 0.0}
        self.best = {"time_s": math.inf, "episode": None}
        self.env_rng_states = None
        self.nf_eval = self.rf_eval = None
        self.last_eval_episode = None
        if ckpt is not None:
            self._restore(ckpt)
        self.log = RunLog(out, cfg, self.counters["episodes"] if ckpt is not None else None)
        OmegaConf.save(cfg, out / "config.yaml")

    # -- environment and collector
    def make_collector(self):
        c = self.cfg.collector
        workers = int(c.workers)
        kwargs = dict(
            frames_per_batch=int(c.frames_per_batch),
            total_frames=-1,
            policy_device=self.device,
            env_device="cpu",
            storing_device="cpu",
        )
        fns = [_EnvFactory(self, w) for w in range(workers)]
        if workers == 1:
            self.env = fns[0]()  # kept: its RNG state goes into checkpoints
            return Collector(self.env, self.actor, **kwargs)
        self.env = None
        return MultiSyncCollector(fns, self.actor, **kwargs)

    # -- one MADDPG update
    def update(self) -> dict:
        a = self.cfg.algo
        batch = self.replay.sample().to(self.device)
        if float(a.reward_scale) != 1.0:
            key = ("next", AGENTS, "reward")
            batch.set(key, batch.get(key) * float(a.reward_scale))
        out = self.loss(batch)
        la, lv = out["loss_actor"], out["loss_value"]
        for name, value in (("loss_actor", la), ("loss_value", lv)):
            if not torch.isfinite(value):
                raise TrainingError(
                    f"{name} is {value.item()} at update {self.counters['updates'] + 1} "
                    f"(episode {self.counters['episodes']}); stopped. The last good checkpoint "
                    f"is kept in {self.out / 'checkpoints'}"
                )
        # Both backward passes before either step: the actor's graph holds the critic's weights.
        # loss_actor reaches only the actor (critic params detached), loss_value only the critic.
        self.opt_critic.zero_grad(set_to_none=True)
        self.opt_actor.zero_grad(set_to_none=True)
        lv.backward()
        la.backward()
        self._clip(self.loss.value_network_params)
        self._clip(self.loss.actor_network_params)
        self.opt_critic.step()
        self.opt_actor.step()
        self.updater.step()
        self.counters["updates"] += 1
        return {k: float(v.detach()) for k, v in out.items()}

    def _clip(self, params) -> None:
        if self.cfg.algo.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(list(params.values(True, True)), float(self.cfg.algo.grad_clip))

    # -- evaluation
    def evaluate(self) -> dict:
        """Greedy policy, nearest frontier and random frontier on the held-out maps (paired starts).

        The baselines are run once (their episodes do not change) and kept in checkpoints."""
        method = PolicyMethod(
            policy=self.actor, n_agents=self.n, map_shape=self.map_shape, device=str(self.device)
        )
        if self.nf_eval is None:
            self.nf_eval = [self._episode(NearestFrontier(), k) for k in range(len(self.eval_maps))]
        if self.rf_eval is None:
            self.rf_eval = [self._episode(RandomFrontier(seed=k), k) for k in range(len(self.eval_maps))]
        was_training = self.actor.training
        self.actor.eval()
        try:
            ours = [self._episode(method, k) for k in range(len(self.eval_maps))]
        finally:
            self.actor.train(was_training)
        t = float(np.mean([m.time_s for m in ours]))
        nf = float(np.mean([m.time_s for m in self.nf_eval]))
        return {
            "time_s": t,
            "nf_time_s": nf,
            "rf_time_s": float(np.mean([m.time_s for m in self.rf_eval])),
            "time_ratio": t / nf,
            "distance_m": float(np.mean([m.distance_m for m in ours])),
            "coverage": float(np.mean([m.coverage for m in ours])),
            "completed": float(np.mean([m.completed for m in ours])),
        }

    def _episode(self, method, k: int):
        world = ExplorationWorld(self.eval_maps[k], self.world_cfg)
        return run_episode(world, method, seed=int(self.cfg.eval.start_seed) + k)

    # -- checkpoints
    def _payload(self) -> dict:
        states = None
        if self.env is not None:
            states = [self.env.base_env.core.rng.bit_generator.state]
        payload = {
            "config": OmegaConf.to_container(self.cfg, resolve=True),
            "model": self.model_cfg,
            "n_agents": self.n,
            "map_shape": list(self.map_shape),
            "loss": _learned_state(self.loss),
            "actor": self.actor.state_dict(),
            "optim": {"actor": self.opt_actor.state_dict(), "critic": self.opt_critic.state_dict()},
            "counters": dict(self.counters),
            "best": dict(self.best),
            "nf_eval": self.nf_eval,
            "rf_eval": self.rf_eval,
            "rng": {
                "torch": torch.get_rng_state(),
                "python": random.getstate(),
                "replay": None if self._replay_rng is None else self._replay_rng.get_state(),
                "env": states,
            },
        }
        if self.cfg.checkpoint.replay_buffer:
            payload["replay"] = self.replay.state_dict()
        return payload

    def save(self, name: str) -> pathlib.Path:
        return save_checkpoint(self.out / "checkpoints" / name, self._payload())

    def _restore(self, ckpt: dict) -> None:
        try:
            missing, unexpected = self.loss.load_state_dict(ckpt["loss"], strict=False)
            missing = [k for k in missing if not k.startswith(_ESTIMATOR)]
            if missing or unexpected:
                raise RuntimeError(f"missing keys {missing[:5]}, unexpected keys {unexpected[:5]}")
        except RuntimeError as err:
            raise CheckpointError(
                f"checkpoint {self.cfg.resume}: the weights do not fit this model: {err}"
            ) from err
        self.opt_actor.load_state_dict(ckpt["optim"]["actor"])
        self.opt_critic.load_state_dict(ckpt["optim"]["critic"])
        self.counters.update(ckpt["counters"])
        self.best.update(ckpt.get("best", {}))
        self.nf_eval, self.rf_eval = ckpt.get("nf_eval"), ckpt.get("rf_eval")
        rng = ckpt["rng"]
        torch.set_rng_state(rng["torch"])
        random.setstate(rng["python"])
        self.env_rng_states = rng.get("env")
        if rng.get("replay") is not None and self._replay_rng is not None:
            self._replay_rng.set_state(rng["replay"])
        if "replay" in ckpt:
            self.replay.load_state_dict(ckpt["replay"])

    def _prune(self) -> None:
        periodic = sorted((self.out / "checkpoints").glob("ep*.pt"))
        for old in periodic[: -int(self.cfg.checkpoint.keep)]:
            old.unlink()

    # -- the loop
    def run(self) -> dict:
        cfg = self.cfg
        total = int(cfg.episodes)
        if self.counters["episodes"] >= total:
            raise ValueError(
                f"the checkpoint already has {self.counters['episodes']} episodes; raise episodes= "
                f"above it to train on"
            )
        collector = self.make_collector()
        returns, times = deque(maxlen=20), deque(maxlen=20)
        losses = {}
        t0 = time.perf_counter() - float(self.counters["wall_s"])
        budget = None if cfg.max_minutes is None else float(cfg.max_minutes) * 60.0
        started = time.perf_counter()
        bar = _progress(bool(cfg.progress), total, self.counters["episodes"])
        every_eval, every_ckpt = int(cfg.eval.every_episodes), int(cfg.checkpoint.every_episodes)
        stop_reason = "episodes"
        if every_eval and self.counters["episodes"] == 0:
            self._evaluate_and_log()  # the untrained greedy policy: the curve's starting point
        try:
            for data in collector:
                self.counters["frames"] += data.numel()
                done = data.get(("next", "done")).reshape(-1)
                flat = data.reshape(-1)
                self.replay.extend(mark_segments(data))
                a = cfg.algo
                if len(self.replay) >= max(int(a.warmup_transitions), int(a.batch_size)):
                    for _ in range(int(a.updates_per_batch)):
                        losses = self.update()
                    if isinstance(collector, MultiSyncCollector):
                        collector.update_policy_weights_()
                for idx in torch.nonzero(done).reshape(-1).tolist():
                    step = flat[idx]["next"]
                    self.counters["episodes"] += 1
                    self.counters["wall_s"] = time.perf_counter() - t0
                    ret = float(step.get(EPISODE_REWARD)[0, 0])
                    m = step.get("metrics")
                    row = {
                        "episode": self.counters["episodes"],
                        "frames": self.counters["frames"],
                        "updates": self.counters["updates"],
                        "wall_s": round(self.counters["wall_s"], 2),
                        "return": round(ret, 4),
                        "time_s": float(m["time_s"]),
                        "distance_m": float(m["distance_m"]),
                        "coverage": float(m["coverage"]),
                        "decisions": int(m["decisions"]),
                        "completed": int(bool(step.get("terminated"))),
                        **{
                            k: round(losses[k], 5)
                            for k in ("loss_actor", "loss_value", "q_mean")
                            if k in losses
                        },
                    }
                    self.log.write("train", row)
                    returns.append(ret)
                    times.append(row["time_s"])
                    ep = self.counters["episodes"]
                    if every_eval and ep % every_eval == 0:
                        self._evaluate_and_log()
                    if every_ckpt and ep % every_ckpt == 0:
                        self.save(f"ep{ep:07d}.pt")
                        self._prune()
                    if bar is not None:
                        bar.update(1)
                        post = {
                            "ret": f"{np.mean(returns):.1f}",
                            "time_s": f"{np.mean(times):.1f}",
                            "upd": self.counters["updates"],
                        }
                        if budget is not None:  # the ETA counts episodes; the budget may end the run first
                            left = max(0.0, budget - (time.perf_counter() - started)) / 60
                            post["budget_left"] = f"{left:.1f}min"
                        bar.set_postfix(post)
                    if ep >= total:
                        break
                if self.counters["episodes"] >= total:
                    break
                if budget is not None and time.perf_counter() - started > budget:
                    stop_reason = "max_minutes"
                    break
        finally:
            collector.shutdown()
            if bar is not None:
                bar.close()
        self.counters["wall_s"] = time.perf_counter() - t0
        if every_eval and self.last_eval_episode != self.counters["episodes"]:
            self._evaluate_and_log()
        last = self.save("last.pt")
        plot_learning_curve(self.out)
        return {
            "stop": stop_reason,
            "checkpoint": str(last),
            **self.counters,
            "best_eval_time_s": self.best["time_s"],
            "best_episode": self.best["episode"],
        }

    def _evaluate_and_log(self) -> None:
        res = self.evaluate()
        ep = self.last_eval_episode = self.counters["episodes"]
        self.log.write(
            "eval",
            {
                "episode": ep,
                "updates": self.counters["updates"],
                "wall_s": round(self.counters["wall_s"], 2),
                **{k: round(v, 4) for k, v in res.items()},
            },
        )
        if res["time_s"] < self.best["time_s"]:
            self.best = {"time_s": res["time_s"], "episode": ep}
            self.save("best.pt")
        plot_learning_curve(self.out)


_ESTIMATOR = "_value_estimator."


def _learned_state(loss) -> dict:
    """The loss module's weights (online and target), without the value estimator's constants
    (gamma, lambda come from the config, so a resumed run may change them)."""
    return {k: v for k, v in loss.state_dict().items() if not k.startswith(_ESTIMATOR)}


class _EnvFactory:
    """Picklable env constructor (a worker's seed, the resumed RNG state) for the collectors."""

    def __init__(self, trainer: Trainer, worker: int):
        self.maps, self.cfg = trainer.train_maps, trainer.world_cfg
        self.distances = trainer.actor.net.distances  # the model's extra observation keys
        self.seed = int(trainer.cfg.seed) * 1000 + worker
        states = trainer.env_rng_states
        self.rng_state = states[worker] if states is not None and worker < len(states) else None
        self.transforms = [InitTracker(), RewardSum(in_keys=[(AGENTS, "reward")], out_keys=[EPISODE_REWARD])]
        if trainer.actor.net.lstm is not None:
            self.transforms.append(primer(trainer.actor, trainer.n))

    def __call__(self) -> TransformedEnv:
        env = ExplorationEnv(self.maps, self.cfg, seed=self.seed, distances=self.distances)
        if self.rng_state is not None:
            env.core.rng.bit_generator.state = self.rng_state
        return TransformedEnv(env, Compose(*[t.clone() for t in self.transforms]))


def _progress(enabled: bool, total: int, initial: int):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="ep", desc="tbde-train", dynamic_ncols=True)


def train(cfg: DictConfig, out: pathlib.Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(cfg, out)
    try:
        return trainer.run()
    finally:
        trainer.log.close()


@hydra.main(config_path=CONFIG_DIR, config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    out = pathlib.Path(cfg.out) if cfg.out else pathlib.Path(HydraConfig.get().runtime.output_dir)
    try:
        summary = train(cfg, out)
    except (ValueError, TrainingError) as err:
        print(f"tbde-train: {err}", file=sys.stderr)
        sys.exit(2)
    import json

    print(json.dumps(summary, default=str))


if __name__ == "__main__":
    main()
