"""Gaits: fixed points of the k-stride map, Floquet multipliers, stability; and the shared engines
(``damped_newton``, natural continuation ``march``, ``section_jacobian``, ``order_multipliers``).

The design tools built on gaits live in their own modules, imported on use (they are
``gc.sensitivity``, ``gc.identify`` and ``gc.optimize``): ``cycles.sensitivity`` (exact
derivatives of a gait, identification) and ``cycles.optimize`` (design optimisation).
They are not re-exported here, so that ``gaitcycle.cycles.sensitivity`` is the module."""

from .floquet import order_multipliers, section_jacobian
from .gait import Gait, GaitNotFound, find_gait, multipliers
from .natural import march, secant_predict
from .newton import Newton
from .solve import NewtonSolution, NewtonStatus, damped_newton

__all__ = [
    "Gait",
    "GaitNotFound",
    "Newton",
    "NewtonSolution",
    "NewtonStatus",
    "damped_newton",
    "find_gait",
    "march",
    "multipliers",
    "order_multipliers",
    "secant_predict",
    "section_jacobian",
]
