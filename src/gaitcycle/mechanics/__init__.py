"""Mechanics from energies: Euler–Lagrange equations and plastic impacts by autodiff."""

from .impact import contact_jacobian, plastic_impact
from .lagrangian import Lagrangian, point_masses
from .walker import Walker, planar_walker

__all__ = ["Lagrangian", "Walker", "contact_jacobian", "planar_walker", "plastic_impact", "point_masses"]
