"""Families of gaits: continuation of branches, bifurcations, branch switching, orbit diagrams."""

from .branch import Branch, SpecialPoint
from .continuation import continuation, multipliers_of
from .discrete import discrete_map_model
from .kernel import Lens
from .orbit import OrbitDiagram, orbit_diagram
from .problem import ContinuationOptions, GaitProblem, Natural, PseudoArclength
from .switching import cascade, switch_branch

__all__ = [
    "Branch",
    "ContinuationOptions",
    "GaitProblem",
    "Lens",
    "Natural",
    "OrbitDiagram",
    "PseudoArclength",
    "SpecialPoint",
    "cascade",
    "continuation",
    "discrete_map_model",
    "multipliers_of",
    "orbit_diagram",
    "switch_branch",
]
