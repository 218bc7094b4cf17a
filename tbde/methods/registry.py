"""Every method by name, classical and learned: `METHODS`, `method_class` and `make_method`."""

from __future__ import annotations

from tbde.methods.assignment import Assignment
from tbde.methods.base import Method
from tbde.methods.coordinated_utility import CoordinatedUtility
from tbde.methods.dme_drl import DMEDRLMethod
from tbde.methods.nearest_frontier import NearestFrontier
from tbde.methods.next_best_view import NextBestView
from tbde.methods.planning_based import PlanningBased
from tbde.methods.random_frontier import RandomFrontier
from tbde.methods.tbde_net import PolicyMethod
from tbde.networks.checkpoint_file import load_policy
from tbde.networks.factory import model_config

#: Methods that need nothing but the robot's view.
CLASSICAL_METHODS: dict[str, type[Method]] = {
    cls.name: cls
    for cls in (NearestFrontier, NextBestView, PlanningBased, CoordinatedUtility, Assignment, RandomFrontier)
}
#: Methods that run a trained policy (they need ``checkpoint=``).
LEARNED_METHODS: dict[str, type[Method]] = {cls.name: cls for cls in (PolicyMethod, DMEDRLMethod)}
METHODS: dict[str, type[Method]] = {**CLASSICAL_METHODS, **LEARNED_METHODS}


def method_class(name: str) -> type[Method]:
    """The class of a method name; ``"<name>:<label>"`` is a labelled variant of ``<name>`` (e.g.
    ``tbde_net:ppo``, one of several checkpoints in a sweep)."""
    cls = METHODS.get(name.split(":", 1)[0])
    if cls is None:
        raise ValueError(f"unknown method {name!r}; known methods: {', '.join(sorted(METHODS))}")
    return cls


def make_method(name: str, **params) -> Method:
    """A new method by its `name` (see METHODS), built with `params` (its constructor's keywords)."""
    cls = method_class(name)
    try:
        return cls(**params)
    except TypeError as err:  # an unknown keyword
        raise ValueError(f"bad parameters for method {name!r}: {err}") from err


def learned_method(checkpoint: str) -> str:
    """The learned method that runs a checkpoint: its model's action head decides."""
    _, meta = load_policy(checkpoint)
    head = model_config(meta["model"]).action_head
    return next(name for name, cls in LEARNED_METHODS.items() if head in cls.action_heads)
