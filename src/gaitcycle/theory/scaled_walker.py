"""The simplest walker in Garcia's scaled variables, exact (Makarenkov (1.3), (2.1)-(2.2), (3.2)-(3.4)).

With γ = δ^{3/2}, θ = δ^{1/2} Θ, φ = δ^{1/2} Φ (time unchanged), the equations (1.1)-(1.2)
become (2.1)-(2.2). Here they are kept *exact*: no term is dropped, so the remainders
o_i(δ) are exactly what the full equations give and the scaled stride map is conjugate
to the exact one, P_scaled(z; δ) = P_exact(√δ z; γ = δ^{3/2}) / √δ. Every √δ cancels:
with S(u) = sin √u / √u and C(u) = cos √u (entire functions of u),

    Θ̈ = (Θ − δ) S(δ(Θ − δ)²)                                  sin(θ − γ)/√δ
    Φ̈ = Θ̈ + δ Θ̇² Φ S(δΦ²) − C(δ(Θ − δ)²) Φ S(δΦ²)           (1.1b)/√δ

so the flow, the reset and the map are analytic in δ, also at δ = 0 and for δ < 0, and
forward-mode autodiff in δ is exact there. At δ = 0 this is (4.1):
Θ̈ = Θ, Φ̈ + Φ = Θ (the printed (4.1) has "Φ̈ − Φ − Φ̇ = 0", a misprint; its solution
(4.2) is that of Φ̈ + Φ = Θ).

Reset (2.2): Θ⁺ = −Θ⁻, Θ̇⁺ = c Θ̇⁻, Φ⁺ = −2Θ⁻, Φ̇⁺ = c (1 − c) Θ̇⁻ with c = C(4δΘ⁻²) and
1 − c = 2δΘ⁻² S(δΘ⁻²)², the exact form of 1 − ½δ(2Θ)² + o3 and ½δ(2Θ)² + o4.
Section (3.1)/(3.3): z = (θ, ω) = (Θ⁺, Θ̇⁺), lifted to (θ, ω, 2θ, (1 − C(4δθ²)) ω).
Guard (3.4): Φ = 2Θ crossing up, armed after it crossed down, exactly as in the exact
model; the down crossing is the mid-stance pass of the swing foot at T2/2 (4.7), which
Section 4 says to ignore as a strike.

    >>> import gaitcycle.theory.scaled_walker as sw
    >>> [round(t, 5) for t in sw.period_roots()]
    [3.14159, 3.81209]
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit
from ..hybrid.integrate import Integrator
from ..hybrid.system import DOWN, UP, Crossing, Guard, HybridSystem
from ..hybrid.section import PostImpactSection
from ..maps.stride import flow_map, return_map
from ..models.base import Model, Param

__all__ = [
    "C_sqrt",
    "S_sqrt",
    "alpha",
    "closed_form_jacobian",
    "family",
    "from_exact",
    "model",
    "period_equation",
    "period_roots",
    "scaled_map",
    "state_at",
    "strike_time",
    "system",
    "to_exact",
    "truncated_map",
    "truncated_strike_time",
    "zero_delta_solution",
]

NAMES = ("Theta", "Theta_dot", "Phi", "Phi_dot")

_S = [(-1.0) ** k / math.factorial(2 * k + 1) for k in range(12)]  # sin √u/√u = Σ (−u)^k/(2k+1)!
_C = [(-1.0) ** k / math.factorial(2 * k) for k in range(13)]  # cos √u = Σ (−u)^k/(2k)!


def _entire(u, coef, pos, neg):
    # Taylor series for |u| < 1 (error below 1e-25), closed form elsewhere; the double
    # `where` keeps derivatives finite on both branches.
    small = jnp.abs(u) < 1.0
    us = jnp.where(small, u, 0.0)
    poly = coef[-1]
    for c in coef[-2::-1]:
        poly = poly * us + c
    ub = jnp.where(small, 4.0, u)
    r = jnp.sqrt(jnp.abs(ub))
    return jnp.where(small, poly, jnp.where(ub > 0, pos(r), neg(r)))


def S_sqrt(u):
    """S(u) = sin(√u)/√u, an entire function (sinh(√−u)/√−u for u < 0)."""
    return _entire(u, _S, lambda r: jnp.sin(r) / r, lambda r: jnp.sinh(r) / r)


def C_sqrt(u):
    """C(u) = cos(√u), an entire function (cosh(√−u) for u < 0)."""
    return _entire(u, _C, jnp.cos, jnp.cosh)


def flow(x, p):
    Theta, Theta_dot, Phi, Phi_dot = x
    d = p["delta"]
    a = Theta - d  # (θ − γ)/√δ
    Theta_dd = a * S_sqrt(d * a**2)  # sin(θ − γ)/√δ; (2.1a): Θ − δ − δΘ³/6 + o1
    sin_phi = Phi * S_sqrt(d * Phi**2)  # sin(φ)/√δ
    Phi_dd = Theta_dd + d * Theta_dot**2 * sin_phi - C_sqrt(d * a**2) * sin_phi  # (2.1b)
    return jnp.stack([Theta_dot, Theta_dd, Phi_dot, Phi_dd])


def heel_strike(x, p):
    return x[2] - 2.0 * x[0]  # Φ − 2Θ, (3.4)


def _one_minus_c(Theta, d):
    return 2.0 * d * Theta**2 * S_sqrt(d * Theta**2) ** 2  # 1 − cos(2√δΘ), no cancellation


def reset(x, p):
    Theta, Theta_dot = x[0], x[1]
    omc = _one_minus_c(Theta, p["delta"])
    c = 1.0 - omc
    return jnp.stack([-Theta, c * Theta_dot, -2.0 * Theta, c * omc * Theta_dot])  # (2.2)


def fall(x, p):
    d = p["delta"]
    return d * (x[0] - d) ** 2 - 0.25 * jnp.pi**2  # (θ − γ)² = π²/4: the hip on the ground


def lift(z, p):
    theta, omega = z[0], z[1]
    return jnp.stack([theta, omega, 2.0 * theta, _one_minus_c(theta, p["delta"]) * omega])  # (3.3)


def chart(x, p):
    return x[:2]


system = HybridSystem(
    flow=flow,
    guard=Guard(heel_strike, UP, armed_after=(Crossing(heel_strike, DOWN),)),
    reset=reset,
    fall=fall,
    state_names=NAMES,
)

section = PostImpactSection(chart, lift, ("theta", "omega"))

model = Model(
    name="simplest_scaled",
    title="Simplest walker in scaled variables (Garcia et al. 1998; Makarenkov (2.1)-(2.2))",
    citation="Makarenkov, eqs. (1.3), (2.1)-(2.2), (3.2)-(3.4)",
    system=system,
    section=section,
    params=(
        Param(
            "delta",
            0.0433,
            "1",
            "scale δ = γ^{2/3}",
            low=-0.5,
            high=1.0,
            symbol="δ",
            hint="δ = slope^(2/3) is small and positive for walking downhill",
        ),
    ),
    fall_text="the hip reached the ground",
)


def _p(delta):
    return {"delta": jnp.asarray(delta, dtype=float)}


def scaled_map(z, delta, integrator: Integrator | None = None):
    """P(θ, ω, δ) of (3.2): the post-impact (Θ, Θ̇) after one stride from (θ, ω). NaN on failure."""
    return return_map(system, section, z, _p(delta), k=1, integrator=integrator)[0]


def strike_time(z, delta, integrator: Integrator | None = None):
    """T(θ, ω, δ) of (3.4), the time of the armed strike (the crossing at T2/2 is skipped)."""
    return return_map(system, section, z, _p(delta), k=1, integrator=integrator)[2][0]


def state_at(t, z, delta, integrator: Integrator | None = None):
    """(Θ, Θ̇, Φ, Φ̇)(t, θ, ω, δ): the flow from the lifted (3.3) for a fixed time, no events."""
    p = _p(delta)
    return flow_map(system, lift(jnp.asarray(z, dtype=float), p), p, t, integrator=integrator)


def to_exact(z, delta):
    """Scaled (θ, ω) to the exact walker's (θ, θ̇) at slope γ = δ^{3/2}, by (1.3)."""
    return np.sqrt(delta) * np.asarray(z, dtype=float)


def from_exact(x, slope):
    """Exact (θ, θ̇) at slope γ to scaled (θ, ω) with δ = γ^{2/3}, by (1.3)."""
    return np.asarray(x, dtype=float) / slope ** (1.0 / 3.0)


# ---- (2.1)-(2.2) truncated: the o_i(δ) remainders set to zero ------------------------------------


def flow_truncated(x, p):
    Theta, Theta_dot, Phi, Phi_dot = x
    d = p["delta"]
    Theta_dd = Theta - d - d * Theta**3 / 6.0  # (2.1a), o1 = 0
    Phi_dd = Theta_dd - Phi + d * Theta_dot**2 * Phi + 0.5 * d * Theta**2 * Phi + d * Phi**3 / 6.0  # (2.1b), o2 = 0
    return jnp.stack([Theta_dot, Theta_dd, Phi_dot, Phi_dd])


def reset_truncated(x, p):
    Theta, Theta_dot = x[0], x[1]
    e = 2.0 * p["delta"] * Theta**2  # ½δ(2Θ)²
    return jnp.stack([-Theta, (1.0 - e) * Theta_dot, -2.0 * Theta, (1.0 - e) * e * Theta_dot])  # (2.2), o3 = o4 = 0


def lift_truncated(z, p):
    theta, omega = z[0], z[1]
    return jnp.stack([theta, omega, 2.0 * theta, 2.0 * p["delta"] * theta**2 * omega])  # (3.3), o4 = 0


#: (2.1)-(2.2) exactly as printed, remainders dropped: the same map at δ = 0 and the same
#: P_δ, but different second δ-derivatives, hence a different Θ1 and τ2.
system_truncated = HybridSystem(
    flow=flow_truncated,
    guard=Guard(heel_strike, UP, armed_after=(Crossing(heel_strike, DOWN),)),
    reset=reset_truncated,
    state_names=NAMES,
)
section_truncated = PostImpactSection(chart, lift_truncated, ("theta", "omega"))


def truncated_map(z, delta, integrator: Integrator | None = None):
    """P(θ, ω, δ) of the truncated (2.1)-(2.2), o_i = 0."""
    return return_map(system_truncated, section_truncated, z, _p(delta), k=1, integrator=integrator)[0]


def truncated_strike_time(z, delta, integrator: Integrator | None = None):
    return return_map(system_truncated, section_truncated, z, _p(delta), k=1, integrator=integrator)[2][0]


# ---- δ = 0: closed forms of Section 4 --------------------------------------------------------


def zero_delta_solution(t, theta, omega):
    """(Θ, Θ̇, Φ, Φ̇)(t, θ, ω, 0) in closed form, (4.2) and its time derivative."""
    ch, sh, c, s = jnp.cosh(t), jnp.sinh(t), jnp.cos(t), jnp.sin(t)
    Theta = theta * ch + omega * sh  # (4.2a) = ½e^{−t}(1 + e^{2t})θ + ½e^{−t}(e^{2t} − 1)ω
    Theta_dot = theta * sh + omega * ch
    Phi = 1.5 * theta * c + 0.5 * Theta - 0.5 * omega * s  # (4.2b)
    Phi_dot = -1.5 * theta * s + 0.5 * Theta_dot - 0.5 * omega * c
    return jnp.stack([Theta, Theta_dot, Phi, Phi_dot])


def alpha(T):
    """α(T) = −(1 + e^T)/(−1 + e^T) of (4.4): fixed points at δ = 0 are ω = α(T)θ."""
    return -(1.0 + np.exp(T)) / (np.exp(T) - 1.0)


def period_equation(T):
    """Left side of (4.5): −3 + 3e^T + 3(−1 + e^T) cos T + sin T + e^T sin T."""
    e = np.exp(T)
    return -3.0 + 3.0 * e + 3.0 * (e - 1.0) * np.cos(T) + np.sin(T) + e * np.sin(T)


def period_roots(lo: float = 0.1, hi: float = 2 * math.pi, n: int = 2000) -> list[float]:
    """Roots of (4.5) on (lo, hi), by sign changes on a grid refined with Brent's method."""
    from scipy.optimize import brentq

    ts = np.linspace(lo, hi, n)
    g = period_equation(ts)
    roots = []
    for a, b, ga, gb in zip(ts[:-1], ts[1:], g[:-1], g[1:]):
        if ga == 0.0:
            roots.append(float(a))
        elif ga * gb < 0:
            roots.append(float(brentq(period_equation, a, b, xtol=1e-15, rtol=1e-15)))
    return roots


def family(T):
    """ξ(s) = (s, α(T) s), the family (4.4) of fixed points of P(·, 0) with period T."""
    a = float(alpha(T))

    def xi(s, args=None):
        return jnp.stack([s, a * s])

    return xi


def closed_form_jacobian(T, theta=1.0):
    """P_(θ,ω)(θ, α(T)θ, 0) from the closed form (4.2) and the implicit strike time (6.1)-(6.2).

    An independent check of the integrated map's autodiff Jacobian: no ODE is solved.
    Returns (matrix (6.3), T_(θ,ω) (6.1), (Θ, Θ̇)_t, (Θ, Θ̇)_(θ,ω)).
    """
    theta = float(theta)
    z = np.array([theta, float(alpha(T)) * theta])
    return tuple(np.asarray(v) for v in disk_jit(_closed_form_jacobian_kernel, (), (np.asarray(float(T)), z)))


def _closed_form_jacobian_kernel(T, z):
    """``closed_form_jacobian`` as one compiled program (eagerly it ran some fifty small ones)."""
    X = lambda t, z: zero_delta_solution(t, z[0], z[1])  # noqa: E731
    F = lambda t, z: X(t, z)[2] - 2.0 * X(t, z)[0]  # (6.2)
    F_t = jax.grad(F, 0)(T, z)
    F_z = jax.grad(F, 1)(T, z)
    T_z = -F_z / F_t  # (6.1)
    X_t = jax.jacfwd(X, 0)(T, z)[:2]
    X_z = jax.jacfwd(X, 1)(T, z)[:2]
    D0 = jnp.diag(jnp.array([-1.0, 1.0]))  # Δ0
    J = D0 @ (jnp.outer(X_t, T_z) + X_z)
    return J, T_z, X_t, X_z
