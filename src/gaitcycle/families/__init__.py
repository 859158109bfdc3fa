"""Families of gaits: continuation of branches, bifurcations, branch switching, orbit diagrams."""

from .branch import Branch, SpecialPoint
from .continuation import continuation, multipliers_of
from .kernel import Lens
from .problem import ContinuationOptions, GaitProblem, Natural, PseudoArclength
from .switching import cascade, switch_branch

__all__ = [
    "Branch",
    "ContinuationOptions",
    "GaitProblem",
    "Lens",
    "Natural",
    "PseudoArclength",
    "SpecialPoint",
    "cascade",
    "continuation",
    "multipliers_of",
    "switch_branch",
]
