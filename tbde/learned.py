"""A trained TBDE-Net policy as an exploration method (``tbde_net``), driving an ExplorationWorld.

It builds the env's observation of the team (`tbde.envs.core.observe`), runs the actor once
per decision step for every robot (as in training, so the LSTM state advances for all) and
returns the goals of the asking robots: the masked argmax (the paper's test-time rule), or a
sample with ``greedy=False``. Each robot's policy sees only its own view.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from tbde.envs.core import observe
from tbde.envs.world import ExplorationWorld
from tbde.methods.base import Method

AGENTS = "agents"
_OBS = ("local_map", "cell", "teammate_cell", "teammate_goal", "teammate_age")


class PolicyMethod(Method):
    """``PolicyMethod(checkpoint=path)`` or ``PolicyMethod(policy=actor, n_agents=n, map_shape=(h, w))``."""

    name = "tbde_net"

    def __init__(
        self,
        checkpoint: str | None = None,
        policy=None,
        n_agents: int | None = None,
        map_shape: tuple[int, int] | None = None,
        greedy: bool = True,
        device: str = "cpu",
        threads: int | None = None,
    ):
        if (checkpoint is None) == (policy is None):
            raise ValueError(
                "tbde_net needs exactly one of checkpoint=<path> (a tbde-train checkpoint) or policy="
            )
        if checkpoint is not None:
            from tbde.checkpoint import load_policy

            policy, meta = load_policy(checkpoint, device)
            n_agents, map_shape = int(meta["n_agents"]), tuple(meta["map_shape"])
        if n_agents is None or map_shape is None:
            raise ValueError("policy= needs n_agents and map_shape")
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.policy, self.n_agents, self.map_shape = policy, int(n_agents), tuple(map_shape)
        self.greedy, self.device = bool(greedy), torch.device(device)
        net = getattr(policy, "net", None)
        lstm = getattr(net, "lstm", None)
        self.hidden = None if lstm is None else lstm.lstm.lstm.hidden_size
        self.distances = bool(getattr(net, "distances", False))  # the planner's path lengths as inputs
        self._state = None
        self._first = True

    def check_task(self, team_size: int, map_shape: tuple[int, int]) -> None:
        if team_size != self.n_agents:
            raise ValueError(
                f"tbde_net was trained for {self.n_agents} robots (one policy per robot); "
                f"it cannot run a team of {team_size}"
            )
        if tuple(map_shape) != self.map_shape:
            raise ValueError(f"tbde_net was built for {self.map_shape} maps; this map is {tuple(map_shape)}")

    def reset(self, n_robots: int) -> None:
        self.check_task(n_robots, self.map_shape)
        self._first = True
        if self.hidden is not None:
            z = torch.zeros(n_robots, 1, self.hidden, device=self.device)
            self._state = (z, z.clone())

    def goals(self, world: ExplorationWorld) -> dict[int, int]:
        if self._first:
            self.check_task(world.n, (world.h, world.w))
        o = {k: torch.from_numpy(v).to(self.device) for k, v in observe(world, self.distances).items()}
        n = world.n
        agents = {
            "observation": {k: o[k] for k in _OBS + (("target_distance",) if self.distances else ())},
            "action_mask": o["action_mask"],
            "acting": o["acting"],
        }
        if self._state is not None:
            agents["recurrent_state_h"], agents["recurrent_state_c"] = self._state
        td = TensorDict(
            {
                AGENTS: TensorDict(agents, batch_size=(n,)),
                "state": {k: o[k] for k in ("global_map", "cells", "goals", "goal_distance") if k in o},
                "is_init": torch.tensor([self._first], device=self.device),
            },
            batch_size=(),
        )
        kind = InteractionType.DETERMINISTIC if self.greedy else InteractionType.RANDOM
        with torch.no_grad(), set_interaction_type(kind):
            out = self.policy(td)
        if self._state is not None:
            self._state = (
                out.get(("next", AGENTS, "recurrent_state_h")),
                out.get(("next", AGENTS, "recurrent_state_c")),
            )
        self._first = False
        action = out.get((AGENTS, "action")).cpu()
        return {i: int(action[i]) for i in world.asking}
