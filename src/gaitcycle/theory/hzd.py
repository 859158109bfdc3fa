"""Hybrid zero dynamics (Fridman, Aoustin & Plestan, (31)–(39)): ``ZeroDynamics`` lives in
``gaitcycle.mechanics.zero_dynamics``, since the models expose their reduced model; this
module re-exports it for one release."""

from ..mechanics.zero_dynamics import ZeroDynamics

__all__ = ["ZeroDynamics"]
