"""A plastic impact that adds a holonomic constraint between two links of a chain: a joint lock.

A knee that reaches its stop (McGeer 1990; Hsu Chen 2007) locks the shank to the
thigh: from the instant of impact on, the constraint c(q, p) = 0 holds (for absolute
link angles, c = q_thigh − q_shank). The stop gives the two links equal and opposite
impulsive couples, i.e. a generalized impulse Aᵀ λ with A = ∂c/∂q, and the lock is
plastic (the links do not bounce apart). Integrating M(q) q̈ + ... = Aᵀ Λ(t) over the
instant gives, with M = ∂²T/∂q̇² of the chain *before* the lock,

    M (q̇⁺ − q̇⁻) = Aᵀ λ,
    A q̇⁺ = 0              (the locked links move together after the impact),

the same linear system as the plastic foot strike of ``mechanics.impact``
(``plastic_impact`` with D_e → M and J_c → A): the contact is between two links instead
of between a foot and the ground. The chain's other contacts (the stance foot, pinned)
are in M already, which is the pinned chain's; finite forces do not act in an instant.

Because Aᵀ λ has no component along any motion that leaves c unchanged, the momentum
conjugate to every such motion is conserved through the lock: for absolute angles, the
whole walker's angular momentum about the stance foot (all angles turned together) and
the swing leg's about the hip (thigh and shank turned together). The shank's own angular
momentum about the knee is *not* conserved: it changes by the stop's couple impulse λ.

After the lock the chain has fewer coordinates: ``reduce(q, p)`` maps the unlocked
coordinates to the locked chain's (e.g. (q1, q2, q3) → (q1, q2)), and the locked
velocities are its tangent map applied to q̇⁺.

    >>> import jax.numpy as jnp
    >>> from gaitcycle.mechanics import Lagrangian
    >>> from gaitcycle.mechanics.chain import JointLock
    >>> T = lambda q, qd, p: 0.5 * (qd[0] ** 2 + 3.0 * qd[1] ** 2)   # two uncoupled wheels
    >>> V = lambda q, p: 0.0 * q[0]
    >>> lock = JointLock(Lagrangian(T, V, 2), lambda q, p: q[0:1] - q[1:2], lambda q, p: q[:1])
    >>> lock(jnp.array([0.0, 0.0, 4.0, 0.0]), {})   # inertias 1 and 3 meet: q̇⁺ = 4 / (1 + 3)
    Array([0., 1.], dtype=float64)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from .impact import contact_jacobian, plastic_impact
from .lagrangian import Lagrangian

__all__ = ["JointLock"]


@dataclass(frozen=True)
class JointLock:
    """Δ(x⁻, p) of a plastic impact that adds the constraint ``constraint(q, p) = 0`` (k rows).

    ``lagrangian`` is the chain before the lock (n coordinates; its ``mass_matrix`` is M);
    ``reduce(q, p)`` gives the locked chain's coordinates. A callable ``lock(x, p)`` from
    x = (q, q̇) ∈ ℝ²ⁿ to the locked chain's state (reduce(q), ∂reduce/∂q · q̇⁺). Frozen and
    made of functions, so that compiled kernels can be keyed on it.
    """

    lagrangian: Lagrangian
    constraint: Callable
    reduce: Callable

    def __post_init__(self):
        if not isinstance(self.lagrangian, Lagrangian):
            raise ValueError(f"JointLock: lagrangian must be a Lagrangian, got {self.lagrangian!r}")
        for name in ("constraint", "reduce"):
            if not callable(getattr(self, name)):
                raise ValueError(f"JointLock: {name} must be a function of (q, p), got {getattr(self, name)!r}")

    def impact(self, x_minus, p):
        """(q̇⁺, λ): the velocities just after the lock, still in the unlocked coordinates, and the
        stop's impulse λ (k,), from M (q̇⁺ − q̇⁻) = Aᵀ λ, A q̇⁺ = 0 (``plastic_impact``)."""
        n = self.lagrangian.n
        q, qdot = x_minus[:n], x_minus[n:]
        M = self.lagrangian.mass_matrix(q, p)
        A = jnp.atleast_2d(contact_jacobian(self.constraint, q, p))  # A = ∂c/∂q, (k, n)
        return plastic_impact(M, A, qdot)

    def __call__(self, x_minus, p):
        n = self.lagrangian.n
        qdot_plus, _ = self.impact(x_minus, p)
        q_new, qdot_new = jax.jvp(lambda q: self.reduce(q, p), (x_minus[:n],), (qdot_plus,))
        return jnp.concatenate([q_new, qdot_new])
