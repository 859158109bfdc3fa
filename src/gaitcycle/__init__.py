"""gaitcycle: walking limit cycles of hybrid mechanical systems.

hybrid system → stride map → gait (fixed point, multipliers) → branch, basin → report.

    >>> import gaitcycle as gc
    >>> g = gc.find_gait(gc.models.simplest, params={"slope": 0.009})
    >>> g.stable, round(g.period, 6)
    (True, 3.882464)
"""

from . import _config  # noqa: F401  (float64, compilation cache)
from . import models
from .errors import ComputationError, GaitcycleError, RefusedResult, UsageError
from .cycles import Gait, GaitNotFound, Newton, find_gait
from .cycles.sensitivity import Identification, NotDifferentiable, Sensitivity, identify, sensitivity
from .hybrid import DOWN, UP, AbstractIntegrator, Crossing, Guard, HybridSystem, Integrator, LeanDOP853, StrideStatus
from .maps import (
    FullState,
    PostImpactSection,
    Section,
    Walk,
    iterate,
    return_map,
    saltation_jacobian,
    simulate,
    stride,
    stride_batch,
    stride_jacobian,
)
from .models import Model, Param, Params, get_model, list_models, register

__version__ = "0.1.0"

__all__ = [
    "ComputationError",
    "GaitcycleError",
    "RefusedResult",
    "UsageError",
    "Crossing",
    "DOWN",
    "FullState",
    "Gait",
    "GaitNotFound",
    "Guard",
    "HybridSystem",
    "AbstractIntegrator",
    "Integrator",
    "LeanDOP853",
    "Model",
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
    "Sensitivity",
    "sensitivity",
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
