"""Plastic impact of a planar chain, in extended coordinates (Fridman, Aoustin & Plestan, (5)–(6)).

Add the stance-foot position (x₀, y₀) to the angles, q_e = (q, x₀, y₀), so that the
chain is free in the plane with inertia matrix D_e(q_e). At the strike the ground
gives the swing foot an impulse I (two components) and the old stance foot leaves the
ground freely. Integrating the dynamics over the instant of impact gives

    D_e (q̇_e⁺ − q̇_e⁻) = J_cᵀ I + B_e w       (5), with an optional torque impulse w,
    J_c q̇_e⁺ = 0                               (6), the new stance foot does not slip,

with J_c = ∂r_swing/∂q_e the swing-foot Jacobian and q̇_e⁻ = (q̇⁻, 0, 0), since the old
stance foot was at rest. Both are solved at once as the linear system

    ⎡ D_e  −J_cᵀ ⎤ ⎡ q̇_e⁺ ⎤   ⎡ D_e q̇_e⁻ + B_e w ⎤
    ⎣ J_c    0   ⎦ ⎣  I   ⎦ = ⎣        0          ⎦ .

Finite forces (gravity, Coriolis, bounded torques) do no work in an instant and do
not enter; ``w`` is for impulsive actuation only.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["plastic_impact"]


def plastic_impact(D_e, J_c, qdot_e_minus, generalized_impulse=None):
    """Post-impact extended velocities and the contact impulse: ``(qdot_e_plus, I)``.

    ``D_e``: (N, N) extended inertia; ``J_c``: (c, N) contact Jacobian; ``qdot_e_minus``:
    (N,); ``generalized_impulse``: optional (N,) term B_e w.
    """
    N, c = D_e.shape[0], J_c.shape[0]
    K = jnp.block([[D_e, -J_c.T], [J_c, jnp.zeros((c, c), dtype=D_e.dtype)]])
    top = D_e @ qdot_e_minus
    if generalized_impulse is not None:
        top = top + generalized_impulse
    sol = jnp.linalg.solve(K, jnp.concatenate([top, jnp.zeros(c, dtype=top.dtype)]))
    return sol[:N], sol[N:]


def contact_jacobian(point, q_e, p):
    """J_c = ∂point/∂q_e for a contact point ``point(q_e, p) -> (2,)``."""
    return jax.jacfwd(point)(q_e, p)
