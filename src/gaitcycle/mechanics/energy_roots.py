"""Roots of the energy relation (22) of Freidovich, Mettin, Shiriaev & Spong for a 2-DOF walker.

A period-1 gait of a walker with two coordinates passes from the pre-impact state
(q⁻, d, h) to the post-impact state (q⁺, b, f). The velocity reset is linear,
(b, f) = A (d, h) with A = ∂Δ_q̇/∂q̇⁻ at q⁻; its first row fixes h and its second f,
both affine in the pre-impact stance velocity d (``reset_velocities``):

    h(d) = (b − A₁₁ d) / A₁₂,        f(d) = A₂₁ d + A₂₂ h(d).

Along the continuous arc the energy is conserved, so (22)

    F(d) = E(q⁻, d, h(d)) − E(q⁺, b, f(d)) = 0,

and E is quadratic in the velocities, so F is exactly quadratic in d: three values
F(0), F(1), F(−1) fix it, and it has up to two real roots (``quadratic_roots``), each a
family of gaits. Root 0 is the one of larger |d| (the compass gait's stable family).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

__all__ = ["energy_relation_roots", "quadratic_roots", "reset_matrix", "reset_velocities"]


def quadratic_roots(F: Callable):
    """The two roots of an exactly quadratic F(d) = A₂ d² + A₁ d + F(0), larger |d| first.

    A₂ = (F(1) + F(−1))/2 − F(0), A₁ = (F(1) − F(−1))/2; the roots are
    (−A₁ ∓ √(A₁² − 4 A₂ F(0))) / (2 A₂), NaN (both) where the discriminant is negative.
    The NaN is chosen explicitly (``jnp.where`` on the discriminant), not produced by √.
    """
    F0, F1, Fm = F(0.0), F(1.0), F(-1.0)
    A2, A1 = 0.5 * (F1 + Fm) - F0, 0.5 * (F1 - Fm)
    disc = A1**2 - 4.0 * A2 * F0
    sq = jnp.sqrt(jnp.where(disc >= 0, disc, jnp.nan))
    r = jnp.stack([(-A1 - sq) / (2 * A2), (-A1 + sq) / (2 * A2)])
    return jnp.where(jnp.abs(r[0]) >= jnp.abs(r[1]), r, r[::-1])


def reset_matrix(reset: Callable, q_minus, p):
    """A = ∂Δ_q̇/∂q̇⁻ at q⁻ (by jacfwd at q̇⁻ = 0): the impact map ``reset(x, p)`` is linear in the velocities."""
    return jax.jacfwd(lambda v: reset(jnp.concatenate([q_minus, v]), p)[2:])(jnp.zeros(2))


def reset_velocities(A, b, d):
    """(9): (f, h) with (b, f) = A (d, h): h = (b − A₁₁ d)/A₁₂, f = A₂₁ d + A₂₂ h."""
    h = (b - A[0, 0] * d) / A[0, 1]
    f = A[1, 0] * d + A[1, 1] * h
    return f, h


def energy_relation_roots(energy: Callable, q_minus, q_plus, A, b, p):
    """(22): the roots d of E(q⁻, d, h(d)) = E(q⁺, b, f(d)), larger |d| first, and f at each root.

    ``energy(x, p)``: the walker's total energy at the state x = (q, q̇); ``A``: the
    velocity reset matrix at q⁻; ``b``: the post-impact stance velocity. Returns
    ``(roots, f_of_roots)``, NaN where the roots are complex.
    """

    def F(d):
        f, h = reset_velocities(A, b, d)
        return energy(jnp.concatenate([q_minus, jnp.stack([d, h])]), p) - energy(
            jnp.concatenate([q_plus, jnp.stack([b, f])]), p
        )

    r = quadratic_roots(F)
    f = jax.vmap(lambda d: reset_velocities(A, b, d)[0])(r)
    return r, f
