"""What a run keeps besides its learner, as state objects with ``state_dict()`` / ``load_state_dict()``
(tensors and plain data only: a checkpoint loads weights_only).

- `Progress`: the counters, the best evaluation so far, the last losses, the last evaluated episode.
- `RandomStreams`: the learner process's torch and python random states, and every collector
  worker's (the env's numpy state and, in a worker process, its torch state) as of the last
  checkpoint.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import torch


def _counters() -> dict:
    return {"episodes": 0, "frames": 0, "updates": 0, "rounds": 0, "wall_s": 0.0}


@dataclass
class Progress:
    """How far the run is: ``counters`` (episodes, frames, updates, update rounds, wall seconds), the
    ``best`` greedy evaluation (its mean time and episode), the last update round's ``losses`` and the
    episode of the last evaluation."""

    counters: dict = field(default_factory=_counters)
    best: dict = field(default_factory=lambda: {"time_s": math.inf, "episode": None})
    losses: dict = field(default_factory=dict)
    last_eval_episode: int | None = None

    def state_dict(self) -> dict:
        return {"counters": dict(self.counters), "best": dict(self.best), "losses": dict(self.losses),
                "last_eval_episode": self.last_eval_episode}

    def load_state_dict(self, state: dict) -> None:
        self.counters.update(state["counters"])
        self.best.update(state.get("best", {}))
        self.losses = dict(state.get("losses", {}))
        self.last_eval_episode = state.get("last_eval_episode")


def worker_states(saved) -> list[dict] | None:
    """The per-worker states of a checkpoint (older checkpoints saved the env's numpy state alone)."""
    if saved is None:
        return None
    return [s if s is None or "env" in s else {"env": s, "torch": None} for s in saved]


class RandomStreams:
    """The run's random states outside the learner. ``workers``: every collector worker's, as the
    last checkpoint took them (`tbde.training.collectors.snapshot`); None before one."""

    def __init__(self):
        self.workers: list[dict] | None = None
        self._loaded: dict | None = None

    def state_dict(self) -> dict:
        return {"torch": torch.get_rng_state(), "python": random.getstate(), "env": self.workers}

    def load_state_dict(self, state: dict) -> None:
        """Set this process's states now (and again in `reapply`) and keep the workers'."""
        self.workers = worker_states(state.get("env"))
        self._loaded = {"torch": state["torch"], "python": state["python"]}
        self._apply()

    def reapply(self) -> bool:
        """Once the collector is built (building it may draw), set the loaded states again, as right
        after the checkpoint in the run this one continues; whether a state had been loaded."""
        if self._loaded is None:
            return False
        self._apply()
        self._loaded = None
        return True

    def _apply(self) -> None:
        torch.set_rng_state(self._loaded["torch"])
        random.setstate(self._loaded["python"])
