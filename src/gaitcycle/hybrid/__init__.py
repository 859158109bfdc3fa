"""Hybrid systems: flow, guard with arming rule, reset, fall predicate, sections; and their integration."""

from .integrate import AbstractIntegrator, Integrator, StrideStatus
from .lean import LeanDOP853
from .section import FullState, PostImpactSection, Section
from .status import Status
from .system import DOWN, UP, Crossing, Guard, HybridSystem

__all__ = [
    "AbstractIntegrator",
    "Crossing",
    "DOWN",
    "FullState",
    "Guard",
    "HybridSystem",
    "Integrator",
    "LeanDOP853",
    "PostImpactSection",
    "Section",
    "Status",
    "StrideStatus",
    "UP",
]
