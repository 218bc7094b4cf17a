"""Exploration methods: what a robot knows -> its goal."""

from tbde.methods.assignment import Assignment
from tbde.methods.base import Method
from tbde.methods.coordinated_utility import CoordinatedUtility
from tbde.methods.dme_drl import DMEDRLMethod
from tbde.methods.nearest_frontier import NearestFrontier
from tbde.methods.next_best_view import NextBestView
from tbde.methods.planning_based import PlanningBased, predict_teammate
from tbde.methods.random_frontier import RandomFrontier
from tbde.methods.registry import CLASSICAL_METHODS, LEARNED_METHODS, METHODS, make_method, method_class
from tbde.methods.tbde_net import PolicyMethod

__all__ = [
    "CLASSICAL_METHODS",
    "LEARNED_METHODS",
    "METHODS",
    "Assignment",
    "CoordinatedUtility",
    "DMEDRLMethod",
    "Method",
    "NearestFrontier",
    "NextBestView",
    "PlanningBased",
    "PolicyMethod",
    "RandomFrontier",
    "make_method",
    "method_class",
    "predict_teammate",
]
