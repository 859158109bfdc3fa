"""Gait search by a virtual holonomic constraint: Proposition 1 of Freidovich, Mettin, Shiriaev & Spong.

``reduced``: the reduced equations, (9) reset relations, (13)–(14) coefficients, (22)
energy relation, (25)–(26) the constraint ODE and (27) Case 2. ``search``: the grid scan of
(28), Newton in (a, b), natural continuation in a parameter, confirmation by the full
stride map and the cross-validation against full shooting. The paper's table is
``gaitcycle.report.freidovich``.
"""

from .reduced import VHCProblem, case2_slope, coefficients, constraint_ode, energy_roots, reset_relations
from .search import (
    CONFIRM,
    REDUCED,
    Cycle,
    confirm,
    cross_validate,
    energy_root_index,
    follow,
    newton,
    profile,
    scan,
    search,
    stability_boundary,
)

__all__ = [
    "CONFIRM",
    "REDUCED",
    "SCAN",
    "Cycle",
    "VHCProblem",
    "case2_slope",
    "coefficients",
    "confirm",
    "constraint_ode",
    "cross_validate",
    "energy_root_index",
    "energy_roots",
    "follow",
    "newton",
    "profile",
    "reset_relations",
    "scan",
    "search",
    "stability_boundary",
]


def __getattr__(name):  # SCAN (diffrax's Tsit5) is built on first use: importing this package imports no diffrax
    if name == "SCAN":
        import importlib

        return importlib.import_module(f"{__name__}.search").SCAN  # (``search`` here is the function)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
