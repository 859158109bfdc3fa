"""The simplest passive walker (Garcia, Chatterjee, Ruina & Coleman 1998; Makarenkov (1.1)–(1.2)).

Point-mass hip, infinitesimal point-mass feet, legs of length 1, time in units of
√(l/g). State x = (θ, θ̇, φ, φ̇): θ is the stance-leg angle from the slope normal,
φ the angle between the legs; slope γ.

Flow (1.1):
    θ̈ = sin(θ − γ)
    φ̈ = θ̈ + θ̇² sin φ − cos(θ − γ) sin φ

Heel strike when φ = 2θ. Reset (1.2), after relabelling the legs:
    θ⁺ = −θ⁻,  θ̇⁺ = cos 2θ⁻ · θ̇⁻,  φ⁺ = −2θ⁻,  φ̇⁺ = cos 2θ⁻ (1 − cos 2θ⁻) θ̇⁻

Guard rule. With h = φ − 2θ, the swing-foot height is 2 sin(φ/2) sin(φ/2 − θ), so
h > 0 while the foot is behind the stance leg and clear of the ground, and h < 0 while
it is in front and clear. A stride starts with h = 0 and ḣ > 0; at mid-stance the
foot passes the ground (scuffing) and h crosses zero *downward*; the heel strike is
the next *upward* crossing. So the guard is h crossing UP, armed after h has crossed
DOWN. A rule on the sign of θ is not enough: for the short-period gait the scuffing
crossing already has θ < 0 (tests/test_guards.py).

Fall: the hip reaches the ground, |θ − γ| = π/2.

Gaits at small γ follow Garcia's asymptotics θ* ≈ Θ0 γ^{1/3} + Θ1 γ,
θ̇* ≈ α Θ0 γ^{1/3} + (α Θ1 + c1) γ, with α(τ) = −(1 + e^τ)/(e^τ − 1) (Makarenkov (4.4)):
long gait τ0 = 3.812092, Θ0 = 0.970956, Θ1 = −0.270837, c1 = 1.062895 (Garcia et al.
1998, Table 1); short gait τ0 = π, Θ0 = 0.943976 (leading order only). Where the guess
is not good enough, the gait is continued from slope 1e-5, where it is.

The parameters (units, defaults, valid ranges), the catalogued gaits' descriptions and the
title are in ``_catalogue.SIMPLEST`` (readable without JAX); this module builds the model from it.
"""

import math

import jax.numpy as jnp
import numpy as np

from ..hybrid.system import DOWN, UP, Crossing, Guard, HybridSystem
from ..hybrid.section import PostImpactSection
from ._catalogue import SIMPLEST as info
from .base import Model

NAMES = info.state_names


def flow(x, p):
    theta, theta_dot, phi, phi_dot = x
    g = p["slope"]
    theta_dd = jnp.sin(theta - g)  # (1.1a)
    phi_dd = theta_dd + theta_dot**2 * jnp.sin(phi) - jnp.cos(theta - g) * jnp.sin(phi)  # (1.1b)
    return jnp.stack([theta_dot, theta_dd, phi_dot, phi_dd])


def heel_strike(x, p):
    return x[2] - 2.0 * x[0]  # h = φ − 2θ


def reset(x, p):
    theta, theta_dot = x[0], x[1]
    c = jnp.cos(2.0 * theta)
    return jnp.stack([-theta, c * theta_dot, -2.0 * theta, c * (1.0 - c) * theta_dot])  # (1.2)


def fall(x, p):
    return jnp.abs(x[0] - p["slope"]) - 0.5 * jnp.pi  # hip on the ground


def lift(z, p):
    theta, theta_dot = z[0], z[1]
    return jnp.stack([theta, theta_dot, 2.0 * theta, (1.0 - jnp.cos(2.0 * theta)) * theta_dot])


def chart(x, p):
    return x[:2]


def geometry(x, p):
    """Legs of length 1 in world coordinates; the slope frame is rotated by −γ."""
    theta, phi = x[0], x[2]
    c, s = jnp.cos(p["slope"]), jnp.sin(p["slope"])
    rot = lambda v: jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1]])  # noqa: E731
    hip = rot(jnp.stack([-jnp.sin(theta), jnp.cos(theta)]))
    foot = hip - rot(jnp.stack([-jnp.sin(theta - phi), jnp.cos(theta - phi)]))
    zero = jnp.zeros(2)
    return {"stance_leg": jnp.stack([zero, hip]), "swing_leg": jnp.stack([hip, foot]),
            "hip": hip[None], "swing_foot": foot[None]}


def _asymptotic(Theta0, tau0, Theta1=0.0, c1=0.0, *, accepts):
    """A catalogued gait's (guess, accepts, section_guess): z = (θ*, θ̇*) from the asymptotics
    above, computed on the host in Python floats (no JAX program: ``GaitEntry.section_guess``),
    and its lift as the full-state guess."""
    alpha = -(1.0 + math.exp(tau0)) / (math.exp(tau0) - 1.0)

    def section_guess(p):
        g = float(p["slope"])
        theta = Theta0 * g ** (1.0 / 3.0) + Theta1 * g
        theta_dot = alpha * Theta0 * g ** (1.0 / 3.0) + (alpha * Theta1 + c1) * g
        return np.array([theta, theta_dot])

    def guess(p):
        return lift(jnp.asarray(section_guess(p)), p)

    return guess, accepts, section_guess


_MID = 0.5 * (math.pi + 3.812092)  # step times: short gait near π, long gait near 3.81


def _is_long(g):
    return float(g.step_times[0]) > _MID


def _is_short(g):
    return float(g.step_times[0]) < _MID


system = HybridSystem(
    flow=flow,
    guard=Guard(heel_strike, UP, armed_after=(Crossing(heel_strike, DOWN),)),
    reset=reset,
    fall=fall,
    state_names=NAMES,
)

model = Model(
    name=info.name,
    system=system,
    section=PostImpactSection(chart, lift, ("theta", "theta_dot")),
    geometry=geometry,
    **info.fields(long=_asymptotic(0.970956, 3.812092, -0.270837, 1.062895, accepts=_is_long),
                  short=_asymptotic(0.943976, math.pi, accepts=_is_short)),
)
