"""The methods by name: `METHODS` and `make_method`."""

from __future__ import annotations

from tbde.methods.assignment import Assignment
from tbde.methods.base import Method
from tbde.methods.coordinated_utility import CoordinatedUtility
from tbde.methods.nearest_frontier import NearestFrontier
from tbde.methods.next_best_view import NextBestView
from tbde.methods.planning_based import PlanningBased
from tbde.methods.random_frontier import RandomFrontier

METHODS: dict[str, type[Method]] = {
    cls.name: cls
    for cls in (NearestFrontier, NextBestView, PlanningBased, CoordinatedUtility, Assignment, RandomFrontier)
}


#: Methods that need torch, imported on first use so the classical ones stay torch-free.
LEARNED_METHODS = {"tbde_net": ("tbde.learned", "PolicyMethod")}


def make_method(name: str, **params) -> Method:
    """A new method by its `name` (see METHODS), built with `params` (its constructor's keywords)."""
    cls = METHODS.get(name)
    if cls is None and name in LEARNED_METHODS:
        import importlib

        module, attr = LEARNED_METHODS[name]
        cls = getattr(importlib.import_module(module), attr)
    if cls is None:
        known = sorted([*METHODS, *LEARNED_METHODS])
        raise ValueError(f"unknown method {name!r}; known methods: {', '.join(known)}")
    try:
        return cls(**params)
    except TypeError as err:  # an unknown keyword
        raise ValueError(f"bad parameters for method {name!r}: {err}") from err
