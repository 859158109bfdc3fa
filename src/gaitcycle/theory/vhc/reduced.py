"""The reduced equations of Proposition 1 of Freidovich, Mettin, Shiriaev & Spong: (9), (13)–(14), (20)–(27).

For a 2-DOF walker built with ``gaitcycle.mechanics`` (M, C, G by autodiff from its
energies, the impact map from extended coordinates), the continuous arc of a period-1
gait is written as q1 = θ, q2 = φ(θ) (11)–(12), and the search for the gait is reduced
from (a, b, d, T) and a 4th-order ODE (problem (10)) to (a, b) and a 2nd-order ODE in θ.

(a) **Reset relations (9).** The post-impact configuration (a, e) lies on the model's
    post-impact set (its section lift), the pre-impact one is (c, g) = R⁻¹(a, e) (the
    relabelling R, linear), and the velocity reset is linear, (b, f) = A(c, g)(d, h) with
    A = ∂Δ/∂q̇ from the derived impact map. Its first row fixes h, its second f, both
    affine in d (``reset_relations``).
(b) **Coefficients (13)–(14).** Substituting q = (θ, φ), q̇ = ν θ̇, ν = (1, φ'),
    q̈ = ν θ̈ + (0, φ'') θ̇² into M q̈ + C(q, q̇) q̇ + G = 0 gives the two rows of
    α θ̈ + β θ̇² + γ = 0 with α = M ν, β = M (0, φ'') + C(q, ν) ν, γ = G: one
    evaluation of the model's M, C, G (``coefficients``).
(c) **Energy relation (22).** E(c, g, d, h(d)) = E(a, e, b, f(d)) is quadratic in d: up
    to two real roots, each a family of gaits (``energy_roots``; root 0 has the larger
    |d|, the compass gait's stable family).
(d) **ODE (26).** Eliminating θ̈ from (13)–(14) gives K·D + (α₂γ₁ − α₁γ₂) = 0, where
    D = β₁α₂ − β₂α₁ and θ̇² = K(θ, φ, φ') = (E₀(a, b) − V(θ, φ)) / (½ νᵀMν) from the
    conserved energy (20), (25). This is (23) = (25) multiplied out. It is affine in φ''
    (∂/∂φ'' of the left side is −K det M, never zero while θ̇ ≠ 0), so φ'' = f₁ follows
    from one forward-mode derivative, with no symbolic computation and no division by D.
    (26) is integrated from θ = a (φ = e, φ' = f/b) to θ = c and the residuals of (28),
    φ(c) − g and φ'(c) − h/d, are driven to zero by Newton's method in (a, b) (the
    minimum of (28) is zero at a gait, so this minimises (28)).
(e) **Period.** T = ∫ₐᶜ dθ/θ̇ rides along as a quadrature, θ̇ = sign(b)·√K.

**Case 2 (27).** D ≡ 0 on a sub-arc means (θ̇² = K > 0) that α₂γ₁ − α₁γ₂ ≡ 0 there: an
algebraic relation, affine in φ', that is (27), φ' = f₂(θ, φ) (``case2_slope``). Because
(26) is used multiplied out, a zero of D does not stop the integration; D is sampled
along each found cycle and the case is reported (``Cycle.case``).

    >>> import gaitcycle as gc                                   # doctest: +SKIP
    >>> from gaitcycle.theory.vhc import search
    >>> [c.d_root for c in search(gc.get_model("compass"), {"slope": 0.0500909})]
    [0, 1]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from ...hybrid.integrate import Integrator, solver_of
from ...mechanics.energy_roots import energy_relation_roots, reset_matrix, reset_velocities
from ...mechanics.walker import Reset, Walker
from ...models.base import Model

__all__ = ["VHCProblem", "case2_slope", "coefficients", "constraint_ode", "energy_roots", "reset_relations"]


@dataclass(frozen=True)
class VHCProblem:
    """A 2-DOF walker prepared for the reduced search: its hybrid system and post-impact section.

    Build it with ``VHCProblem.of(model)``: the model must come from ``Walker.model`` (its
    reset is a mechanics ``Reset``), have two coordinates and a post-impact section with
    coordinates (q1, q1_dot, q2_dot). Made of functions only, so kernels can be keyed on it.
    """

    system: Any
    section: Any

    @classmethod
    def of(cls, model: Model) -> "VHCProblem":
        if not isinstance(model, Model):
            raise ValueError(f"the reduced search needs a gaitcycle Model, got {type(model).__name__}")
        reset = model.system.reset
        if not isinstance(reset, Reset):
            raise ValueError(
                f"model {model.name!r} is not built through gaitcycle.mechanics (its reset is not a Walker's); "
                "the reduced search needs M, C, G and the impact map from a Walker"
            )
        w = reset.walker
        if w.n != 2:
            raise ValueError(f"the reduced search of Proposition 1 is for 2-DOF walkers; model {model.name!r} has {w.n}")
        c = w.coordinates
        want = (c[0], f"{c[0]}_dot", f"{c[1]}_dot")
        if tuple(model.section.names) != want:
            raise ValueError(
                f"model {model.name!r}: the reduced search needs a post-impact section with coordinates {want}, "
                f"got {tuple(model.section.names)}"
            )
        return cls(model.system, model.section)

    @property
    def walker(self) -> Walker:
        return self.system.reset.walker


# -- (9): reset relations ---------------------------------------------------------------------


def _configurations(prob: VHCProblem, a, p):
    """Post-impact q⁺ = (a, e) on the section, pre-impact q⁻ = (c, g) = R⁻¹(q⁺) (R linear)."""
    q_plus = prob.section.lift(jnp.stack([a, 0.0 * a, 0.0 * a]), p)[:2]
    relabel = lambda q: prob.walker.relabel(q, p)  # noqa: E731
    Rmat = jax.jacfwd(relabel)(q_plus)
    q_minus = jnp.linalg.solve(Rmat, q_plus - relabel(jnp.zeros(2)))
    return q_plus, q_minus


def reset_relations(prob: VHCProblem, a, b, d, p):
    """(9): given (a, b, d), the cycle's (c, e, f, g, h) from the derived reset; also A.

    Returns ``(q_plus, q_minus, f, h, A)`` with q⁺ = (a, e), q⁻ = (c, g) and
    (b, f) = A (d, h). Velocities enter the reset linearly, so A = ∂Δ_q̇/∂q̇⁻.
    """
    q_plus, q_minus = _configurations(prob, a, p)
    A = reset_matrix(prob.system.reset, q_minus, p)
    f, h = reset_velocities(A, b, d)
    return q_plus, q_minus, f, h, A


def energy_roots(prob: VHCProblem, a, b, p):
    """(22): the roots d of E(q⁻, d, h(d)) = E(q⁺, b, f(d)), larger |d| first; NaN if complex.

    The difference of energies is exactly quadratic in d (``mechanics.energy_roots``).
    """
    q_plus, q_minus = _configurations(prob, a, p)
    A = reset_matrix(prob.system.reset, q_minus, p)
    return energy_relation_roots(prob.walker.energy, q_minus, q_plus, A, b, p)[0]


# -- (13)-(14), (20), (23)-(27) ---------------------------------------------------------------


def coefficients(prob: VHCProblem, theta, phi, dphi, ddphi, p):
    """(13)–(14): α = M ν, β = M (0, φ'') + C(q, ν) ν, γ = G at q = (θ, φ), ν = (1, φ').

    M and C(q, ν) ν + G come from the stance Lagrangian's own derivation
    (``Lagrangian.mass_and_forces``: the generated closed form of a symbolic walker such
    as the compass, whose autodiff second derivatives took most of this module's tracing
    time), and C(q, ν) ν is that sum less G = ∂V/∂q."""
    w = prob.walker
    q = jnp.stack([theta, phi])
    nu = jnp.stack([jnp.ones_like(dphi), dphi])
    M, forces = w.stance.mass_and_forces(q, nu, p)
    gamma = w.gravity(q, p)
    alpha = M @ nu
    beta = M @ jnp.stack([jnp.zeros_like(ddphi), ddphi]) + (forces - gamma)
    return alpha, beta, gamma


def _theta_dot_sq(prob: VHCProblem, theta, phi, dphi, E0, p):
    """(25): θ̇² = (E₀ − V(θ, φ)) / (½ νᵀ M ν), from the energy (20) along the constraint."""
    w = prob.walker
    q = jnp.stack([theta, phi])
    nu = jnp.stack([jnp.ones_like(dphi), dphi])
    M = w.stance.mass_and_forces(q, nu, p)[0]
    return (E0 - w.stance.potential(q, p)) / (0.5 * nu @ M @ nu)


def constraint_ode(prob: VHCProblem, theta, phi, dphi, E0, p):
    """(26): φ'' = f₁(θ, φ, φ'; E₀), plus θ̇² (25) and D = β₁α₂ − β₂α₁ at that φ''.

    From K·D + (α₂γ₁ − α₁γ₂) = 0, affine in φ'': φ'' = −N(0)/N'(0) with N' by jvp.
    """
    K = _theta_dot_sq(prob, theta, phi, dphi, E0, p)

    def N(dd):
        al, be, ga = coefficients(prob, theta, phi, dphi, dd, p)
        D = be[0] * al[1] - be[1] * al[0]
        return K * D + (al[1] * ga[0] - al[0] * ga[1])

    N0, dN = jax.jvp(N, (jnp.zeros_like(dphi),), (jnp.ones_like(dphi),))
    dd = -N0 / dN
    al, be, _ = coefficients(prob, theta, phi, dphi, dd, p)
    return dd, K, be[0] * al[1] - be[1] * al[0]


def case2_slope(prob: VHCProblem, theta, phi, p):
    """(27): on a sub-arc with D ≡ 0, α₂γ₁ = α₁γ₂, affine in φ': φ' = f₂(θ, φ)."""

    def S(dphi):
        al, _, ga = coefficients(prob, theta, phi, dphi, 0.0 * dphi, p)  # α, γ do not involve φ''
        return al[1] * ga[0] - al[0] * ga[1]

    S0, dS = jax.jvp(S, (jnp.zeros_like(theta),), (jnp.ones_like(theta),))
    return -S0 / dS


# -- integration of (26) over θ ∈ [a, c] ------------------------------------------------------


def _boundary(prob: VHCProblem, a, b, r, p):
    """Everything fixed by (a, b) and the chosen root of (22): start values and targets of (28)."""
    d = energy_roots(prob, a, b, p)[r]
    q_plus, q_minus, f, h, _ = reset_relations(prob, a, b, d, p)
    E0 = prob.walker.energy(jnp.concatenate([q_plus, jnp.stack([b, f])]), p)
    return d, q_plus, q_minus, f, h, E0


def _integrate(prob: VHCProblem, a, b, r, p, integ: Integrator, dense: int = 0):
    import diffrax  # where a kernel is traced: a process whose kernels are on disk never imports it

    d, q_plus, q_minus, f, h, E0 = _boundary(prob, a, b, r, p)
    th0, th1 = q_plus[0], q_minus[0]
    L = th1 - th0
    sgn = jnp.sign(b)

    def rhs(s, y, args):
        th = th0 + s * L
        dd, K, _ = constraint_ode(prob, th, y[0], y[1], E0, p)
        ok = K > 0  # θ̇² > 0: the walker has not stopped on the way (else no cycle here)
        v = jnp.stack([y[1] * L, dd * L, L / (sgn * jnp.sqrt(jnp.where(ok, K, 1.0))), 0.0 * L])
        # (φ, φ', t, stalls) in s = (θ − a)/(c − a); a stall freezes the state so the solver never sees NaN
        return jnp.where(ok, v, jnp.array([0.0, 0.0, 0.0, 1.0]))

    y0 = jnp.stack([q_plus[1], f / b, 0.0 * b, 0.0 * b])
    y0 = jnp.where(jnp.isfinite(y0), y0, 0.0)  # complex roots of (22): R is NaN below, the solve is trivial
    saveat = diffrax.SaveAt(t1=True, ts=jnp.linspace(0.0, 1.0, dense)) if dense else diffrax.SaveAt(t1=True)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), solver_of(integ), 0.0, 1.0, None, y0, args=None, saveat=saveat,
        stepsize_controller=diffrax.PIDController(rtol=integ.rtol, atol=integ.atol),
        max_steps=integ.max_steps, adjoint=diffrax.ForwardMode(), throw=False,
    )
    ok = (sol.result == diffrax.RESULTS.successful) & jnp.isfinite(d) & (sol.ys[-1][3] == 0)
    yT = jnp.where(ok, sol.ys[-1], jnp.nan)
    R = jnp.stack([yT[0] - q_minus[1], yT[1] - h / d])  # the two terms of (28)
    return R, yT, (d, q_plus, q_minus, f, h, E0), sol

