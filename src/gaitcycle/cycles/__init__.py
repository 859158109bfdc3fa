"""Gaits: fixed points of the k-stride map, Floquet multipliers, stability."""

from .gait import Gait, GaitNotFound, find_gait, multipliers
from .newton import Newton, NewtonStatus

__all__ = ["Gait", "GaitNotFound", "Newton", "NewtonStatus", "find_gait", "multipliers"]
