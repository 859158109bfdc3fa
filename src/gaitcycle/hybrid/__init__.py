"""Hybrid systems: flow, guard with arming rule, reset, fall predicate; and their integration."""

from .integrate import Integrator, StrideStatus
from .lean import LeanDOP853
from .system import DOWN, UP, Crossing, Guard, HybridSystem

__all__ = ["Crossing", "DOWN", "Guard", "HybridSystem", "Integrator", "LeanDOP853", "StrideStatus", "UP"]
