"""Stride maps on sections, their Jacobians, and multi-stride simulation."""

from .section import FullState, PostImpactSection, Section
from .simulate import Walk, simulate, simulate_system
from .stride import Iterates, Stride, flow_map, iterate, return_map, saltation_jacobian, stride, stride_batch, stride_jacobian

__all__ = [
    "FullState",
    "Iterates",
    "PostImpactSection",
    "Section",
    "Stride",
    "Walk",
    "flow_map",
    "iterate",
    "return_map",
    "saltation_jacobian",
    "simulate",
    "simulate_system",
    "stride",
    "stride_batch",
    "stride_jacobian",
]
