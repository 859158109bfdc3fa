"""Virtual constraints (Fridman, Aoustin & Plestan, (29)–(30)): they live in
``gaitcycle.mechanics.virtual_constraints``, since the models build their controllers from
them; this module re-exports them for one release."""

from ..mechanics.virtual_constraints import outputs, polyder, polynomial, polyval, tracking_control

__all__ = ["polynomial", "polyval", "polyder", "outputs", "tracking_control"]
