"""Gaits: fixed points of the k-stride map, Floquet multipliers, stability; and the shared engines
(``damped_newton``, natural continuation ``march``, ``section_jacobian``, ``order_multipliers``)."""

from .floquet import order_multipliers, section_jacobian
from .gait import Gait, GaitNotFound, find_gait, multipliers
from .natural import march, secant_predict
from .optimize import Optimization, optimize
from .newton import Newton
from .sensitivity import Identification, NotDifferentiable, Sensitivity, identify, sensitivity
from .solve import NewtonSolution, NewtonStatus, damped_newton

__all__ = [
    "Gait",
    "GaitNotFound",
    "Identification",
    "Newton",
    "NewtonSolution",
    "NewtonStatus",
    "NotDifferentiable",
    "Optimization",
    "Sensitivity",
    "damped_newton",
    "find_gait",
    "identify",
    "march",
    "multipliers",
    "optimize",
    "order_multipliers",
    "secant_predict",
    "section_jacobian",
    "sensitivity",
]
