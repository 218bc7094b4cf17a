"""The team reward of one decision step, from what the step did (`RewardWeights`, paper 4.2)."""

from __future__ import annotations

from tbde.world.config import RewardWeights


def reward_terms(w: RewardWeights, new_m2: float, repeat_m2: float, elapsed_s: float, decisions: int,
                 completed: bool, explored_before: float, explored_after: float) -> dict[str, float]:
    """The step's reward terms (they sum to the reward), in `tbde.envs.keys.REWARD_TERM_NAMES` order.

    ``explored_before`` / ``explored_after``: the explored fraction of the free space at the step's
    start and end, the potential of ``kind="time"``'s shaping."""
    complete = w.completion if completed else 0.0
    if w.kind == "time":
        shaping = w.shaping * (w.shaping_gamma**elapsed_s * explored_after - explored_before)
        return {"explore": shaping, "repeat": 0.0, "time": -w.time * elapsed_s, "decision": 0.0,
                "complete": complete}
    return {"explore": w.new_area * new_m2, "repeat": -w.repeat_area * repeat_m2, "time": -w.time * elapsed_s,
            "decision": -w.decision * decisions, "complete": complete}
