"""Hybrid systems: flow, guard with arming rule, reset, fall predicate; and their integration."""

from .integrate import AbstractIntegrator, Integrator, StrideStatus
from .lean import LeanDOP853
from .status import Status
from .system import DOWN, UP, Crossing, Guard, HybridSystem

__all__ = ["AbstractIntegrator", "Crossing", "DOWN", "Guard", "HybridSystem", "Integrator", "LeanDOP853", "Status", "StrideStatus", "UP"]
