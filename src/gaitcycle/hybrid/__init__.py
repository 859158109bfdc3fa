"""Hybrid systems: flow, guard with arming rule, reset, fall predicate, sections; and their integration."""

from .integrate import AbstractIntegrator, Integrator, StrideStatus
from .lean import LeanDOP853
from .section import FullState, PostImpactSection, Section
from .status import Status
from .system import DOWN, UP, Crossing, Domain, Guard, HybridSystem, MultiDomainSystem

__all__ = [
    "AbstractIntegrator",
    "Crossing",
    "DOWN",
    "Domain",
    "FullState",
    "Guard",
    "HybridSystem",
    "Integrator",
    "LeanDOP853",
    "MultiDomainSystem",
    "PostImpactSection",
    "Section",
    "Status",
    "StrideStatus",
    "UP",
]
