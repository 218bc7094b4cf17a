"""Behaviour-cloning warm start by DAgger (Ross et al. 2011) over a classical teacher (or that teacher
improved by rollouts on the ground truth: ``tbde.training.rollout_teacher``).

Episodes on the training maps are driven by a mixture of the teacher and the learner (the
teacher's share falls from 1 to 0 over ``beta_episodes``); at every decision each acting robot's
observation (the same candidate tokens the learner sees) is stored with the teacher's choice for
it, and the actor is fitted by cross-entropy on a sample of everything seen so far. Decisions
whose teacher choice is not among the robot's candidates are left out.
"""

from __future__ import annotations

import dataclasses
import random
from collections import deque
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from tbde.envs.keys import ACTING, ACTION_MASK, LOGITS
from tbde.envs.observation import observation_tensordict, observe
from tbde.envs.schema import EnvOptions
from tbde.methods import PolicyMethod, make_method
from tbde.training.rollout_teacher import RolloutTeacher
from tbde.world.candidate_tokens import CandidateBuilder
from tbde.world.config import WorldConfig
from tbde.world.maps import GridMap
from tbde.world.world import ExplorationWorld


@dataclass
class WarmStartReport:
    episodes: int
    samples: int
    #: share of the last ``agreement_decisions`` decisions (a window over the last episodes, at most
    #: `AGREEMENT_WINDOW`) in which the learner's greedy choice was the teacher's cell; None: no decision
    agreement: float | None
    loss: float
    agreement_decisions: int = 0


def clone_loss(actor, batch: TensorDict, labels: torch.Tensor, mask_key) -> tuple[torch.Tensor, torch.Tensor]:
    """(cross-entropy of the teacher's cells, whether the argmax agrees) over the acting robots.

    ``batch``: (B,) observations (agents (B, n)); ``labels``: (B, n) teacher cells, -1 where none."""
    with set_interaction_type(InteractionType.DETERMINISTIC):  # the loss reads the logits: draw no action
        out = actor(batch.clone(False))
    logits, mask = out.get(LOGITS), out.get(mask_key)
    logp = torch.log_softmax(logits.masked_fill(~mask, float("-inf")), -1)
    valid = labels >= 0
    picked = logp.gather(-1, labels.clamp(min=0).unsqueeze(-1)).squeeze(-1)
    valid &= torch.isfinite(picked)
    loss = -torch.where(valid, picked, torch.zeros_like(picked)).sum() / valid.sum().clamp_min(1)
    agree = ((logp.argmax(-1) == labels) & valid).sum() / valid.sum().clamp_min(1)
    return loss, agree


#: decisions the reported agreement is taken over (across episodes: one episode can hold a single decision)
AGREEMENT_WINDOW = 256


class DAggerWarmStart:
    """``run(actor, optimizer)`` trains the actor toward ``teacher``'s choices; returns a report."""

    def __init__(self, maps: list[GridMap], world: WorldConfig, teacher: str, candidates: int, episodes: int,
                 beta_episodes: int, updates_per_episode: int, batch_size: int, capacity: int, seed: int,
                 mask_key=ACTION_MASK, team_sizes=(), progress: bool = False, turns: bool = True,
                 rollouts: int = 0, rollout_margin: float = 0.0):
        self.maps, self.world, self.teacher_name = maps, world, teacher
        self.rollouts = rollouts  # > 0: the teacher looks ahead over that many targets (RolloutTeacher)
        self.rollout_margin = rollout_margin
        self.candidates, self.episodes, self.beta_episodes = candidates, episodes, max(1, beta_episodes)
        self.updates, self.batch_size, self.capacity = updates_per_episode, batch_size, capacity
        self.rng = random.Random(seed)
        self.seed = seed
        self.mask_key = mask_key
        self.turns = turns  # the learner decides in turn, as in the training env
        self.progress = progress
        self.team_sizes = list(team_sizes) or [world.n_robots]
        self.data: dict[int, list[tuple[TensorDict, torch.Tensor]]] = {}  # per team size (they stack apart)
        self.builder = CandidateBuilder()

    def _episode(self, actor, k: int, beta: float) -> list[float]:
        n = self.team_sizes[self.rng.randrange(len(self.team_sizes))]
        world = ExplorationWorld(self.maps[self.rng.randrange(len(self.maps))],
                                 dataclasses.replace(self.world, n_robots=n))
        world.reset(seed=self.seed * 100_003 + k)
        teacher = make_method(self.teacher_name)
        if self.rollouts:
            teacher = RolloutTeacher(teacher, self.rollouts, self.rollout_margin)
        teacher.reset(world.n)
        learner = PolicyMethod.from_policy(actor, world.n, (world.h, world.w),
                                           options=EnvOptions(candidates=self.candidates, turns=self.turns))
        learner.reset(world.n)
        agree = []
        while not world.done:
            goals = teacher.goals(world)  # in turn: later robots see the earlier ones' fresh goals
            earlier: dict[int, int] = {}
            for i in world.asking:  # each robot's decision, with the claims the teacher's order made
                arrays = observe(world, False, self.candidates, self.builder,
                                 fresh=earlier if self.turns else None, token_robots=[i],
                                 acting_robots=[i] if self.turns else None)
                labels = torch.full((world.n,), -1, dtype=torch.int64)
                labels[i] = goals[i]
                self._store(observation_tensordict(arrays).select(*self.keys, strict=False), labels)
                earlier[i] = goals[i]
            mine = learner.goals(world)
            agree += [float(mine[i] == goals[i]) for i in goals]
            world.step(goals if self.rng.random() < beta else mine)
        return agree

    def _store(self, td: TensorDict, labels: torch.Tensor) -> None:
        item = (td, labels)
        n = int(labels.shape[0])
        bucket = self.data.setdefault(n, [])
        self.seen[n] = seen = self.seen.get(n, 0) + 1
        cap = max(1, self.capacity // len(self.team_sizes))
        if len(bucket) < cap:
            bucket.append(item)
        else:  # reservoir: every decision seen so far is equally likely to be kept
            j = self.rng.randrange(seen)
            if j < cap:
                bucket[j] = item

    def _sample(self) -> tuple[TensorDict, torch.Tensor]:
        sizes = sorted(self.data)
        n = self.rng.choices(sizes, weights=[len(self.data[s]) for s in sizes])[0]
        bucket = self.data[n]
        idx = [self.rng.randrange(len(bucket)) for _ in range(min(self.batch_size, len(bucket)))]
        return torch.stack([bucket[i][0] for i in idx]), torch.stack([bucket[i][1] for i in idx])

    def run(self, actor, optimizer, out_of_time=None) -> WarmStartReport:
        """``out_of_time()`` (e.g. the run's ``trainer.max_minutes``) ends the cloning after an episode."""
        self.seen: dict[int, int] = {}
        self.keys = [k for k in actor.in_keys if k != "is_init"] + [ACTING]  # only what the actor reads
        recent, loss = deque(maxlen=AGREEMENT_WINDOW), float("nan")
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=self.episodes, unit="ep", desc="warm start (DAgger)", dynamic_ncols=True)
        done = 0
        for k in range(self.episodes):
            if out_of_time is not None and out_of_time():
                break
            done += 1
            beta = max(0.0, 1.0 - k / self.beta_episodes)
            actor.eval()
            with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
                recent.extend(self._episode(actor, k, beta))
            actor.train()
            for _ in range(self.updates):
                batch, labels = self._sample()
                value, _ = clone_loss(actor, batch, labels, self.mask_key)
                optimizer.zero_grad(set_to_none=True)
                value.backward()
                optimizer.step()
                loss = float(value.detach())
            if bar is not None:
                bar.update(1)
                bar.set_postfix(beta=f"{beta:.2f}", agree=f"{np.mean(recent):.2f}" if recent else "-",
                                decisions=len(recent), loss=f"{loss:.3f}")
        if bar is not None:
            bar.close()
        samples = sum(len(b) for b in self.data.values())
        return WarmStartReport(done, samples, float(np.mean(recent)) if recent else None, loss,
                               agreement_decisions=len(recent))
