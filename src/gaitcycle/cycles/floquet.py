"""Floquet multipliers of a gait: the section Jacobian of the k-stride map and its eigenvalues.

On a post-impact section with lift ℓ and chart c, the k-stride map in section
coordinates is Pᵏ_z = c ∘ Pᵏ ∘ ℓ, so by the chain rule

    DPᵏ_z(z) = Dc(Pᵏ(ℓ(z))) · DPᵏ(ℓ(z)) · Dℓ(z)             (``section_jacobian``)

from the full-state Jacobian DPᵏ. Its m eigenvalues are the nontrivial multipliers;
the n − m further eigenvalues of DPᵏ are zero by construction of the section.
Multipliers are listed by decreasing modulus, ties (a complex pair) with the positive
imaginary part first (``order_multipliers``).
"""

from __future__ import annotations

import jax
import numpy as np

__all__ = ["order_multipliers", "section_jacobian"]


def section_jacobian(section, z, x_end, J_full, p):
    """DPᵏ_z = Dc(x_end) · J_full · Dℓ(z): the full-state Jacobian J_full = DPᵏ(ℓ(z)) in section coordinates."""
    D_lift = jax.jacfwd(lambda w: section.lift(w, p))(z)
    D_chart = jax.jacfwd(lambda y: section.chart(y, p))(x_end)
    return D_chart @ J_full @ D_lift


def order_multipliers(mu) -> np.ndarray:
    """``mu`` by decreasing modulus, ties by decreasing imaginary part (μ before μ̄)."""
    mu = np.asarray(mu)
    return mu[np.lexsort((-mu.imag, -np.abs(mu)))]
