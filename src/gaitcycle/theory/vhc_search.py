"""Deprecated import path: the reduced search is now the package ``gaitcycle.theory.vhc``
(``reduced``: the equations; ``search``: the search), and its paper table is
``gaitcycle.report.freidovich.reproduction_rows``. Everything is re-exported here for one release.
"""

from __future__ import annotations

import importlib

from .vhc.reduced import (  # noqa: F401
    VHCProblem,
    _boundary,
    _configurations,
    _integrate,
    _theta_dot_sq,
    case2_slope,
    coefficients,
    constraint_ode,
    energy_roots,
    reset_relations,
)
from .vhc.search import (  # noqa: F401
    CONFIRM,
    REDUCED,
    SCAN,
    SPAN_MIN,
    STRIDE_TOL,
    Cycle,
    _local_minima,
    _march,
    _params,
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
    "reproduction_rows",
    "reset_relations",
    "scan",
    "search",
    "stability_boundary",
]


def __getattr__(name):
    # the paper table moved outward, to report/; imported by name on first use so that this
    # theory module does not import the report layer
    if name == "reproduction_rows":
        return importlib.import_module("gaitcycle.report.freidovich").reproduction_rows
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
