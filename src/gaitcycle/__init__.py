"""gaitcycle: walking limit cycles of hybrid mechanical systems.

hybrid system → stride map → gait (fixed point, multipliers) → branch, basin → report.

    >>> import gaitcycle as gc
    >>> g = gc.find_gait(gc.models.simplest, params={"slope": 0.009})
    >>> g.stable, round(g.period, 6)
    (True, 3.882464)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from . import _config  # noqa: F401  (float64, devices, compilation cache: set before JAX is imported)
from .errors import ComputationError, GaitcycleError, RefusedResult, UsageError

if TYPE_CHECKING:
    from . import models
    from .cycles import Gait, GaitNotFound, Newton, find_gait
    from .cycles.optimize import Optimization, optimize
    from .cycles.sensitivity import Identification, NotDifferentiable, Sensitivity, identify, sensitivity
    from .hybrid import (DOWN, UP, AbstractIntegrator, Crossing, Domain, Guard, HybridSystem, Integrator, LeanDOP853,
                         MultiDomainSystem, StrideStatus)
    from .maps import (FullState, PostImpactSection, Section, Walk, iterate, return_map, saltation_jacobian, simulate,
                       stride, stride_batch, stride_jacobian)
    from .models import Model, Param, Params, get_model, list_models, register
    from .verify import Proof, prove

# Nothing that computes is imported with the package: each public name is loaded from the
# subpackage below on first use (PEP 562), and JAX with it.
_LAZY = {
    **dict.fromkeys(("Gait", "GaitNotFound", "Newton", "find_gait"), "cycles"),
    **dict.fromkeys(("Identification", "NotDifferentiable", "Sensitivity", "identify", "sensitivity"),
                    "cycles.sensitivity"),
    **dict.fromkeys(("Optimization", "optimize"), "cycles.optimize"),
    **dict.fromkeys(("DOWN", "UP", "AbstractIntegrator", "Crossing", "Domain", "Guard", "HybridSystem",
                     "Integrator", "LeanDOP853", "MultiDomainSystem", "StrideStatus"), "hybrid"),
    **dict.fromkeys(("FullState", "PostImpactSection", "Section", "Walk", "iterate", "return_map",
                     "saltation_jacobian", "simulate", "stride", "stride_batch", "stride_jacobian"), "maps"),
    **dict.fromkeys(("Model", "Param", "Params", "get_model", "list_models", "register"), "models"),
    **dict.fromkeys(("Proof", "prove"), "verify"),
}


def __getattr__(name: str) -> Any:
    if name == "models":
        return importlib.import_module(".models", __name__)
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__version__ = "0.1.0"

__all__ = [
    "ComputationError",
    "GaitcycleError",
    "RefusedResult",
    "UsageError",
    "Crossing",
    "DOWN",
    "Domain",
    "FullState",
    "Gait",
    "GaitNotFound",
    "Guard",
    "HybridSystem",
    "AbstractIntegrator",
    "Integrator",
    "LeanDOP853",
    "Model",
    "MultiDomainSystem",
    "Newton",
    "Param",
    "Params",
    "PostImpactSection",
    "Section",
    "StrideStatus",
    "UP",
    "Walk",
    "find_gait",
    "Identification",
    "identify",
    "NotDifferentiable",
    "Optimization",
    "optimize",
    "Sensitivity",
    "sensitivity",
    "Proof",
    "prove",
    "get_model",
    "iterate",
    "list_models",
    "models",
    "register",
    "return_map",
    "saltation_jacobian",
    "simulate",
    "stride",
    "stride_batch",
    "stride_jacobian",
]
