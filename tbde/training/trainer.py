"""The training loop: TBDE-Net trained on the exploration env, by MADDPG (paper 4.3) or PPO.

``Trainer.run`` reads top to bottom: a TorchRL collector plays episodes on the fixed training
maps with the stochastic policy; each batch goes to the objective's learner
(`tbde.training.learners`: MADDPG's trajectory replay and soft-updated targets, or PPO's GAE over
the fresh batch), which updates the actor and the critic; every finished episode is logged;
every ``eval.every_episodes`` the greedy policy explores the held-out maps against nearest and
random frontier; every ``checkpoint.every_episodes`` a checkpoint is written.

Run folder: ``train.csv`` (one row per episode), ``eval.csv``, ``learning_curve.png``,
``checkpoints/`` (``ep<N>.pt``, ``best.pt`` for the best evaluation, ``last.pt``: the newest
checkpoint), ``config.yaml`` and ``wandb/`` (offline).

Kill-safe: a periodic checkpoint is written at the end of the collector batch in which the episode
count reaches a multiple of ``checkpoint.every_episodes`` (``ep<N>.pt`` with N the count then),
after that batch's episodes are logged; it holds everything the run goes on from (the replay
too), then every worker's env starts a new episode (`tbde.training.collectors.restart`), so a run
resumed from it (``resume=<run folder>``, after a ``kill -9``) repeats what this one does next.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import random
import time
from collections import deque

import numpy as np
import torch
from omegaconf import OmegaConf

from tbde.envs.keys import DONE, EPISODE_REWARD, METRICS, TERMINATED, next_key
from tbde.evaluation.store import claim_folder
from tbde.networks.checkpoint_file import check_compatible, load_checkpoint, save_checkpoint
from tbde.networks.factory import action_mask_key, build_actor, env_options
from tbde.training import collectors as coll
from tbde.training import run_checkpoint
from tbde.training.config import TrainConfig
from tbde.training.held_out import HeldOutEvaluation
from tbde.training.learners import TrainingError
from tbde.training.learning_curve import plot_learning_curve
from tbde.training.map_mix import held_out_maps, training_maps
from tbde.training.registry import make_learner
from tbde.training.resume import record_resume
from tbde.training.run_log import RunLog, read_csv
from tbde.training.state import Progress, RandomStreams
from tbde.training.warm_start import DAggerWarmStart

LOSS_COLUMNS = ("loss_actor", "loss_value", "q_mean", "entropy", "q_spread")


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise ValueError(f"device must be auto, cpu, cuda or cuda:<index>, got {name!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} was asked for but CUDA is not available (use device=cpu or auto)")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(f"device {name!r}: this machine has {torch.cuda.device_count()} CUDA device(s) "
                         f"(cuda:0 .. cuda:{torch.cuda.device_count() - 1})")
    return dev


class Trainer:
    """Everything a run holds; ``run()`` trains until ``trainer.episodes`` or ``trainer.max_minutes``."""

    def __init__(self, cfg: TrainConfig, out: pathlib.Path, changes: dict | None = None):
        self.cfg, self.out = cfg, out
        self.device = resolve_device(cfg.device)
        self.n = cfg.env.n_robots
        self.map_shape = (cfg.map_size, cfg.map_size)
        ckpt = None
        if cfg.resume:
            self.resume_path = run_checkpoint.resolve_resume(cfg.resume)
            ckpt = load_checkpoint(self.resume_path)
            check_compatible(ckpt, self.model_dict(), self.n, self.map_shape,
                             source=f"checkpoint {self.resume_path}")
        elif (out / "train.csv").exists() and read_csv(out / "train.csv"):
            raise ValueError(
                f"run folder {str(out)!r} already holds a run (train.csv); pass "
                f"resume={out} to continue it, or choose another out="
            )
        random.seed(cfg.seed)
        torch.manual_seed(cfg.seed)

        # train_maps.count maps of each of train_maps.families (the paper's random maps by default)
        self.train_maps = training_maps(cfg.train_maps, cfg.map_size)
        eval_maps, eval_families = held_out_maps(cfg.eval, cfg.map_size)
        self.held_out = HeldOutEvaluation(eval_maps, cfg.env, cfg.eval.start_seed, self.n, self.map_shape,
                                          self.device, families=eval_families)
        self.actor = build_actor(cfg.model, self.map_shape, self.n).to(self.device)
        # the objective's learner (training.registry): its loss, its critic, optimisers and data
        self.learner = make_learner(cfg, self.actor, self.map_shape, self.device)
        self.progress = Progress()  # counters, best evaluation, last losses
        self.streams = RandomStreams()  # this process's random states and every collector worker's
        self.ray = None
        resume = None
        if ckpt is not None:
            run_checkpoint.restore(self, ckpt, str(self.resume_path))
            source = run_checkpoint.run_folder(self.resume_path)
            episodes = self.progress.counters["episodes"]
            if source == out.resolve():  # it goes on in its own folder
                run_checkpoint.rewind(out / "checkpoints", self.resume_path, episodes)
                source = None
            resume = {"episode": episodes, "rows": ckpt.get("log_rows"), "source": source}
            run_checkpoint.clean_partial(out / "checkpoints")
        elif cfg.init:
            run_checkpoint.init_actor(self, cfg.init)
        self.log = RunLog(out, cfg.logger, cfg, resume)
        if ckpt is not None:  # what the run went on with, and from where: config.yaml is now that
            record_resume(out, self.progress.counters["episodes"], self.resume_path, changes or {})
        OmegaConf.save(OmegaConf.structured(cfg), out / "config.yaml")

    def model_dict(self) -> dict:
        return dataclasses.asdict(self.cfg.model)

    # ------------------------------------------------------------------ the loop
    def run(self) -> dict:
        t = self.cfg.trainer
        if t.episodes == 0:  # the warm start only
            self.clock = _Clock(self.progress.counters["wall_s"], t.max_minutes)
            self.warm_start()
            if self.cfg.eval.every_episodes:
                self.evaluate()
            return self.finish("warm_start")
        if self.progress.counters["episodes"] >= t.episodes:
            raise ValueError(f"the checkpoint already has {self.progress.counters['episodes']} episodes; "
                             "raise trainer.episodes= above it to train on")
        self.clock = _Clock(self.progress.counters["wall_s"], t.max_minutes)
        self.recent = {"return": deque(maxlen=20), "time_s": deque(maxlen=20)}
        bar = _progress(self.cfg.progress, t.episodes, self.progress.counters["episodes"])
        stop, due = "episodes", False
        collector = None
        try:
            collector = self.start_collector()
            if self.progress.counters["episodes"] == 0:
                self.warm_start()
            if self.cfg.eval.every_episodes and self.progress.counters["episodes"] == 0:
                self.evaluate()  # the untrained (or warm-started) greedy policy: the curve's starting point
            for batch in collector:
                self.extend(batch)
                if self.ready_to_update():
                    self.update_many(collector)
                due = False
                for step in finished_episodes(batch):
                    self.log_episode(step)
                    due = self.periodic_work() or due
                    _show(bar, self)
                    if self.progress.counters["episodes"] >= t.episodes:
                        break
                if self.progress.counters["episodes"] >= t.episodes:
                    break
                if due:
                    self.checkpoint(collector)
                    due = False
                if self.clock.spent():
                    stop = "max_minutes"
                    break
            _, self.streams.workers = coll.snapshot(collector)
        finally:
            if collector is not None:
                collector.shutdown()
            if self.ray is not None:
                self.ray.close()
            if bar is not None:
                bar.close()
        return self.finish(stop, due)

    # ------------------------------------------------------------------ its steps
    def start_collector(self):
        """The collector; resumed, its workers get the checkpoint's random states back."""
        c = self.cfg.collector
        if c.backend == "ray":
            from tbde.training.ray_collector import RayRuntime

            self.ray = RayRuntime(self.cfg.ray)
        seed = self.cfg.seed
        factories = [coll.EnvFactory(self.train_maps, self.cfg.env, self.actor, self.n,
                                     coll.worker_seed(seed, w)) for w in range(c.workers)]
        collector = coll.make_collector(c, self.cfg.ray, factories, self.learner.collection_policy(),
                                         self.device)
        if self.streams.reapply():  # resumed: as right after the checkpoint in the run it continues
            states = list(self.streams.workers or [])[: c.workers]
            sd, _ = coll.snapshot(collector)
            coll.restart(collector, sd, states + [None] * (c.workers - len(states)))
            coll.sync_weights(collector, self.learner.collection_policy())
        return collector

    def warm_start(self) -> None:
        """Behaviour cloning by DAgger (``trainer.warm_start``), then the targets copy the actor."""
        ws = self.cfg.trainer.warm_start
        if not ws.episodes:
            return
        options = env_options(self.cfg.model)
        dagger = DAggerWarmStart(self.train_maps, self.cfg.env, ws.teacher, options.candidates,
                                 ws.episodes, ws.beta_episodes, ws.updates_per_episode, ws.batch_size,
                                 ws.capacity, seed=self.cfg.seed, mask_key=action_mask_key(self.cfg.model),
                                 team_sizes=ws.team_sizes, progress=self.cfg.progress,
                                 turns=options.turns, rollouts=ws.rollouts,
                                 rollout_margin=ws.rollout_margin)
        self.warm_start_report = dagger.run(self.actor, self.learner.opt_actor, out_of_time=self.clock.spent)
        self.learner.after_warm_start()

    def extend(self, batch) -> None:
        self.progress.counters["frames"] += batch.numel()
        self.learner.extend(batch)

    def ready_to_update(self) -> bool:
        return self.learner.ready()

    def update_many(self, collector) -> None:
        self.learner.updates = self.progress.counters["updates"]
        try:
            self.progress.losses = self.learner.update_round()
        except TrainingError as err:
            raise TrainingError(f"{err} (episode {self.progress.counters['episodes']}); the last good "
                                f"checkpoint is kept in {self.out / 'checkpoints'}") from None
        self.progress.counters["updates"] = self.learner.updates
        self.progress.counters["rounds"] += 1
        if self.progress.counters["rounds"] % self.cfg.collector.weight_sync_every == 0:
            coll.sync_weights(collector, self.learner.collection_policy())

    def log_episode(self, step) -> None:
        """One train.csv row from the finished episode's last step."""
        c = self.progress.counters
        c["episodes"] += 1
        c["wall_s"] = self.clock.wall_s()
        ret = float(step.get(EPISODE_REWARD)[0, 0])
        m = step.get(METRICS)
        row = {
            "episode": c["episodes"], "frames": c["frames"], "updates": c["updates"],
            "wall_s": round(c["wall_s"], 2), "return": round(ret, 4),
            "time_s": float(m["time_s"]), "distance_m": float(m["distance_m"]),
            "coverage": float(m["coverage"]), "decisions": int(m["decisions"]),
            "completed": int(bool(step.get(TERMINATED))),
            **{k: round(self.progress.losses[k], 5) for k in LOSS_COLUMNS if k in self.progress.losses},
        }
        self.log.write("train", row)
        self.recent["return"].append(ret)
        self.recent["time_s"].append(row["time_s"])

    def periodic_work(self) -> bool:
        """The evaluation due at this episode; whether a checkpoint is due (at the batch's end)."""
        ep = self.progress.counters["episodes"]
        every_eval, every_ckpt = self.cfg.eval.every_episodes, self.cfg.checkpoint.every_episodes
        if every_eval and ep % every_eval == 0:
            self.evaluate()
        return bool(every_ckpt) and ep % every_ckpt == 0

    def checkpoint(self, collector) -> None:
        """ep<N>.pt and last.pt between two batches, then every worker starts a new episode."""
        sd, self.streams.workers = coll.snapshot(collector)
        self.save_periodic()
        coll.restart(collector, sd, self.streams.workers)
        coll.sync_weights(collector, self.learner.collection_policy())

    def save_periodic(self) -> pathlib.Path:
        path = self.save(f"ep{self.progress.counters['episodes']:07d}.pt")
        run_checkpoint.link_last(path)
        run_checkpoint.prune(self.out / "checkpoints", self.cfg.checkpoint.keep)
        return path

    def evaluate(self) -> None:
        """The greedy policy on the held-out maps: an eval.csv row, best.pt when it is the best."""
        res = self.held_out.evaluate(self.actor)
        ep = self.progress.last_eval_episode = self.progress.counters["episodes"]
        self.log.write("eval", {"episode": ep, "updates": self.progress.counters["updates"],
                                "wall_s": round(self.progress.counters["wall_s"], 2),
                                **{k: round(v, 4) for k, v in res.items()}})
        if res["time_s"] < self.progress.best["time_s"]:
            self.progress.best = {"time_s": res["time_s"], "episode": ep}
            self.save("best.pt", replay=False)  # a model to keep, not a point to resume from
        plot_learning_curve(self.out)

    def save(self, name: str, replay: bool = True) -> pathlib.Path:
        return save_checkpoint(self.out / "checkpoints" / name, run_checkpoint.payload(self, replay))

    def finish(self, stop: str, due: bool = False) -> dict:
        p = self.progress
        p.counters["wall_s"] = self.clock.wall_s()
        if self.cfg.eval.every_episodes and p.last_eval_episode != p.counters["episodes"]:
            self.evaluate()
        last = self.out / "checkpoints" / run_checkpoint.LAST
        if due:
            self.save_periodic()
        else:
            self.save(run_checkpoint.LAST)
        plot_learning_curve(self.out)
        summary = {"stop": stop, "checkpoint": str(last), **p.counters,
                   "best_eval_time_s": p.best["time_s"], "best_episode": p.best["episode"]}
        report = getattr(self, "warm_start_report", None)
        if report is not None:  # what the cloning did: its episodes, kept decisions, agreement, loss
            summary["warm_start"] = dataclasses.asdict(report)
        if self.cfg.eval.every_episodes:
            summary["held_out"] = self.held_out_summary()
        return summary

    def held_out_summary(self) -> dict:
        """The greedy policy's mean time on the held-out maps at the start (after any warm start), at
        the end and at its best, beside nearest frontier's and the best classical method's."""
        rows = read_csv(self.out / "eval.csv")
        classical = self.held_out.classical_times()
        best_name = min((k for k in classical if k != "random_frontier"), key=classical.get)
        final = float(rows[-1]["time_s"])
        return {"maps": len(self.held_out.maps), "start_time_s": float(rows[0]["time_s"]),
                "final_time_s": final, "best_time_s": self.progress.best["time_s"],
                "nearest_frontier_s": classical["nearest_frontier"],
                "best_classical": best_name, "best_classical_s": classical[best_name],
                "final_vs_best_classical": round(final / classical[best_name], 4), "classical_s": classical}


def finished_episodes(batch):
    """The "next" entries of the batch's steps that end an episode, in order."""
    flat = batch.reshape(-1)
    done = batch.get(next_key(DONE)).reshape(-1)
    for idx in torch.nonzero(done).reshape(-1).tolist():
        yield flat[idx]["next"]


class _Clock:
    """Wall time of the run (continued across resumes) and the ``max_minutes`` budget of this process."""

    def __init__(self, wall_s: float, max_minutes: float | None):
        self.t0 = time.perf_counter() - float(wall_s)
        self.started = time.perf_counter()
        self.budget = None if max_minutes is None else max_minutes * 60.0

    def wall_s(self) -> float:
        return time.perf_counter() - self.t0

    def spent(self) -> bool:
        return self.budget is not None and time.perf_counter() - self.started > self.budget

    def left_min(self) -> float | None:
        if self.budget is None:
            return None
        return max(0.0, self.budget - (time.perf_counter() - self.started)) / 60


def _progress(enabled: bool, total: int, initial: int):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="ep", desc="tbde-train", dynamic_ncols=True)


def _show(bar, trainer: Trainer) -> None:
    if bar is None:
        return
    bar.update(1)
    recent = trainer.recent
    post = {"ret": f"{np.mean(recent['return']):.1f}", "time_s": f"{np.mean(recent['time_s']):.1f}",
            "upd": trainer.progress.counters["updates"]}
    left = trainer.clock.left_min()
    if left is not None:  # the ETA counts episodes; the budget may end the run first
        post["budget_left"] = f"{left:.1f}min"
    bar.set_postfix(post)


def train(cfg: TrainConfig, out: pathlib.Path, changes: dict | None = None) -> dict:
    """Train into the folder ``out``, which this process holds (``out/.lock``) until it returns: a second
    run on the same folder is refused. ``changes``: the settings a resume changed (`training.resume`)."""
    out.mkdir(parents=True, exist_ok=True)
    threads = torch.get_num_threads()
    with claim_folder(out, "tbde-train"):
        torch.set_num_threads(learner_threads(cfg))
        try:
            trainer = Trainer(cfg, out, changes or {})
            try:
                return trainer.run()
            finally:
                trainer.log.close()
        finally:
            torch.set_num_threads(threads)  # a library call leaves the caller's setting as it was


def learner_threads(cfg: TrainConfig) -> int:
    """``trainer.torch_threads``, or with 0 the cores this process may use, divided among the learner and
    the collector processes (one process with ``collector.workers=1``), less one for the rest of the
    machine; at least 1. More threads than free cores only queue behind another process's work."""
    if cfg.trainer.torch_threads:
        return cfg.trainer.torch_threads
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    local = cfg.collector.backend == "local" and cfg.collector.workers > 1
    processes = 1 + cfg.collector.workers if local else 1
    return max(1, cores // processes - 1)
