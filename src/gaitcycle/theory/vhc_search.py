"""Deprecated import path: the reduced search is now the package ``gaitcycle.theory.vhc``
(``reduced``: the equations; ``search``: the search), and its paper table is
``gaitcycle.report.freidovich.reproduction_rows``. Everything is re-exported here for one release.
"""

from __future__ import annotations

import importlib

from .vhc import *  # noqa: F403
from .vhc import __all__ as _public
from .vhc.reduced import _boundary, _configurations, _integrate, _theta_dot_sq  # noqa: F401
from .vhc.search import SPAN_MIN, STRIDE_TOL, _local_minima, _march, _params  # noqa: F401

__all__ = [*_public, "reproduction_rows"]


def __getattr__(name):
    # the paper table moved outward, to report/; imported by name on first use so that this
    # theory module does not import the report layer
    if name == "reproduction_rows":
        return importlib.import_module("gaitcycle.report.freidovich").reproduction_rows
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
