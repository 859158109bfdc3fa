"""The powered simplest walker: push-off impulse and hip spring (Kuo 2002, J. Biomech. Eng. 124:113-120).

Garcia's simplest walker (``_simplest``: point-mass hip M, infinitesimal feet m, legs of
length l = 1, time in units of √(l/g)), state x = (θ, θ̇, φ, φ̇) and the same post-impact
section, powered in two ways (Kuo 2002, Fig. 1):

* a **push-off** impulse P along the trailing (stance) leg, applied immediately before heel
  strike, in units of M √(g l);
* a **hip spring** of stiffness κ acting on the swing leg, in units of m g l (the spring
  acts on the infinitesimal foot mass only, so it leaves the hip's motion alone).

Every quantity is dimensionless in the simplest walker's scaling: lengths in l, times in
√(l/g), speeds in √(g l), impulses in M √(g l), work in M g l.

Flow (Garcia (1.1) with the spring, as Kuo writes it):
    θ̈ = sin(θ − γ)
    φ̈ = θ̈ + θ̇² sin φ − cos(θ − γ) sin φ − κ φ

The spring torque −κφ acts between the legs and pulls the swing leg towards the stance leg.
(Horchler's implementation of Kuo's model writes the same term as +kφ with k = −κ.)

**Step-to-step transition.** At heel strike (φ = 2θ, the guard of ``_simplest``: h = φ − 2θ
crossing up, armed after it crossed down at mid-stance) the stance foot is at the origin, the
stance leg e_s = (−sin θ, cos θ) and the hip moves with v⁻ = θ̇ e_t, e_t = (−cos θ, −sin θ),
perpendicular to the leg. Two impulses follow at once:

1. push-off P along the trailing leg: v = θ̇⁻ e_t + P e_s. The kinetic energy rises by the
   push-off work W_P = P²/2 (e_s ⊥ e_t), whatever the state.
2. the plastic heel-strike collision of the leading foot: the hip keeps only the velocity
   component perpendicular to the new stance leg, e_n = (sin θ, cos θ) (angular momentum
   about the new contact point conserved). After relabelling, θ⁺ = −θ⁻ and
   θ̇⁺ = v · e_t(θ⁺), with e_t(θ)·e_t(−θ) = cos 2θ and e_s(θ)·e_t(−θ) = sin 2θ.

So the reset (Kuo's v⁺ = v⁻ cos 2α + P sin 2α, α = |θ⁻| half the angle between the legs):

    θ⁺ = −θ⁻,   θ̇⁺ = cos 2θ⁻ · θ̇⁻ + P sin 2θ⁻,   φ⁺ = −2θ⁻,   φ̇⁺ = (1 − cos 2θ⁻) θ̇⁺

The new swing leg (the old stance leg) has an infinitesimal foot, on which the massless leg
acts only along its length, so the foot keeps its velocity perpendicular to that leg: zero,
as it was on the ground (the push-off pushes along the leg). That gives φ̇⁺, the same rule
as Garcia's in terms of θ̇⁺; the reset therefore lands on the simplest walker's section
(φ = 2θ, φ̇ = (1 − cos 2θ) θ̇), and its ``lift`` and ``chart`` are reused. The collision
dissipates W_C = ½ (θ̇⁻² + P²) − ½ θ̇⁺².

**Energy balance.** In single stance E = ½ θ̇² + cos(θ − γ) is conserved (the swing leg's
energy is infinitesimal). Over one step of a periodic gait the hip drops d sin γ (d = 2 sin θ*
the step length), so W_P + d sin γ = W_C; on level ground W_P = W_C = P²/2, and since then
|θ̇⁻| = |θ̇⁺| (θ⁻ = −θ*), P = |θ̇⁻| tan α: Kuo's push-off for steady level walking.

**Small-angle analysis** (level ground, our derivation; ``small_angle``). Linearised, θ̈ = θ
and φ̈ + ω² φ = θ with ω² = 1 + κ; φ̇⁺ is of second order. From θ(0) = θ0, θ(τ) = −θ0 and
the symmetry of the stance phase, θ̇0 = −θ0 coth(τ/2). The swing starts at φ = 2θ0, φ̇ = 0 and
must reach φ(τ) = −2θ0:

    F(τ) = (2 − c) cos ωτ + c coth(τ/2) sin(ωτ)/ω + 2 − c = 0,    c = 1/(2 + κ)

which fixes the step time τ(κ) independently of the amplitude (κ = 0: τ = 3.812092, Garcia's
long gait, and τ = π, the short one). The amplitude comes from the push-off,
P = |θ̇⁻| tan θ0 ≈ θ0² coth(τ/2):

    θ0 ≈ √(P tanh(τ/2)),  step length d ≈ 2 θ0,  speed v ≈ 2 θ0 / τ,
    work per step P²/2 ≈ ½ θ0⁴ coth²(τ/2) ∝ d⁴ at a fixed step time.

A hip torque powering the walker instead (energy put in after a collision at full speed)
must restore the collision loss of the unpowered transition, ½ v² sin² 2α, against the
push-off's ½ v² tan² α: 4 cos⁴ α times the work, 4 at small angles.

The gait's mechanical quantities (``parts["gait_quantities"]``: name -> g(state, period,
params), the signature of ``gc.sensitivity``'s functions) read the post-impact state x* of
a period-1 gait; the pre-impact velocity of the strike that produced it is the reset
inverted, θ̇⁻ = (θ̇* + P sin 2θ*)/cos 2θ*. ``cycle --json`` prints them under "quantities".

The parameters (units, defaults, valid ranges) and the catalogued gait are in
``_catalogue.POWERED``; this module builds the model from it.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ..hybrid.section import PostImpactSection
from ..hybrid.system import HybridSystem
from ._catalogue import POWERED as info
from ._simplest import chart, fall, geometry, lift
from ._simplest import flow as passive_flow
from ._simplest import system as simplest_system
from .base import Model
from .info import Parts

NAMES = info.state_names


def flow(x, p):
    spring = jnp.stack([0.0, 0.0, 0.0, -p["hip_stiffness"] * x[2]])  # −κ φ on φ̈
    return passive_flow(x, p) + spring


def reset(x, p):
    theta, theta_dot = x[0], x[1]
    c, s = jnp.cos(2.0 * theta), jnp.sin(2.0 * theta)
    theta_dot_plus = c * theta_dot + p["push_off"] * s  # v⁺ = v⁻ cos 2α + P sin 2α
    return jnp.stack([-theta, theta_dot_plus, -2.0 * theta, (1.0 - c) * theta_dot_plus])


# -------------------------------------------------------------------- the gait's mechanical quantities
def pre_impact_rate(x, p):
    """θ̇⁻ of the strike that produced the post-impact state x: the reset inverted."""
    theta, theta_dot = x[0], x[1]
    return (theta_dot + p["push_off"] * jnp.sin(2.0 * theta)) / jnp.cos(2.0 * theta)


def push_off_work(x, T, p):
    """W_P = P²/2 per step (units M g l)."""
    return 0.5 * p["push_off"] ** 2 + 0.0 * x[0]


def collision_work(x, T, p):
    """W_C = ½ (θ̇⁻² + P²) − ½ θ̇⁺², the energy the heel strike dissipates (units M g l)."""
    v_minus = pre_impact_rate(x, p)
    return 0.5 * (v_minus**2 + p["push_off"] ** 2) - 0.5 * x[1] ** 2


def step_length(x, T, p):
    """d = 2 sin θ*, the distance between the feet at heel strike (units l)."""
    return 2.0 * jnp.sin(x[0])


def speed(x, T, p):
    """v = d / T, the mean forward speed along the ground (units √(g l)); period-1 gaits."""
    return step_length(x, T, p) / T


def work_per_distance(x, T, p):
    """W_P / d, the push-off work per step length: the mechanical cost of transport W/(M g d)."""
    return push_off_work(x, T, p) / step_length(x, T, p)


GAIT_QUANTITIES = {"push_off_work": push_off_work, "collision_work": collision_work, "step_length": step_length,
                   "speed": speed, "work_per_distance": work_per_distance}


# -------------------------------------------------------------------- small-angle analysis (host)
def step_time_small_angle(kappa: float, *, root: str = "long") -> float:
    """τ(κ): the root of F(τ) above (``root="long"``: the one continued from Garcia's 3.812092
    at κ = 0; ``"short"``: from π). Bisection on a bracket found by scanning, in Python floats."""
    kappa = float(kappa)
    w = math.sqrt(1.0 + kappa)
    c = 1.0 / (2.0 + kappa)

    def F(t):
        return (2.0 - c) * math.cos(w * t) + c * math.sin(w * t) / (w * math.tanh(0.5 * t)) + 2.0 - c

    # the long root lies in (π/ω, 2π/ω) after the short one (≈ π/ω); scan from just above the short root
    lo = (math.pi / w) * (1.0 + 1e-9)
    hi = 2.0 * math.pi / w
    ts = np.linspace(lo, hi, 400)
    fs = [F(t) for t in ts]
    if root == "short":
        return math.pi / w if kappa == 0.0 else _bisect(F, 0.5 * math.pi / w, lo * 1.0000001)
    for a, b, fa, fb in zip(ts[:-1], ts[1:], fs[:-1], fs[1:]):
        if fa == 0.0:
            return float(a)
        if fa * fb < 0:
            return _bisect(F, float(a), float(b))
    raise ValueError(f"no small-angle step time for hip_stiffness = {kappa:g}")


def _bisect(F, a, b):
    fa = F(a)
    for _ in range(200):
        m = 0.5 * (a + b)
        fm = F(m)
        if (fm < 0) == (fa < 0):
            a, fa = m, fm
        else:
            b = m
        if b - a < 1e-15 * max(1.0, abs(a)):
            break
    return 0.5 * (a + b)


def small_angle(push_off: float, hip_stiffness: float = 0.0) -> dict:
    """The level-ground small-angle gait: step time τ, θ0, θ̇0, step length, speed, work per step."""
    tau = step_time_small_angle(hip_stiffness)
    theta0 = math.sqrt(float(push_off) * math.tanh(0.5 * tau))
    return {"step_time": tau, "theta": theta0, "theta_dot": -theta0 / math.tanh(0.5 * tau),
            "step_length": 2.0 * theta0, "speed": 2.0 * theta0 / tau, "push_off_work": 0.5 * float(push_off) ** 2}


# the passive long gait θ* ≈ Θ0 γ^(1/3) + Θ1 γ, θ̇* ≈ α θ* + c1 γ (Garcia et al. 1998, Table 1; ``_simplest``)
_GARCIA = {"Theta0": 0.970956, "Theta1": -0.270837, "c1": 1.062895}


def _section_guess(p):
    """(θ*, θ̇*) from the small-angle analysis; on a downhill slope the passive gait's
    amplitude Θ0 γ^(1/3) is added in quadrature, with Garcia's O(γ) terms (host floats, no
    JAX program)."""
    P, kappa, g = float(p["push_off"]), float(p["hip_stiffness"]), float(p["slope"])
    tau = step_time_small_angle(kappa)
    alpha = -1.0 / math.tanh(0.5 * tau)  # Garcia's α(τ) = −(1 + e^τ)/(e^τ − 1)
    passive = _GARCIA["Theta0"] ** 2 * g ** (2.0 / 3.0) if g > 0 else 0.0
    theta0 = math.sqrt(P * math.tanh(0.5 * tau) + passive)
    if g > 0:
        theta0 += _GARCIA["Theta1"] * g
        return np.array([theta0, alpha * theta0 + _GARCIA["c1"] * g])
    return np.array([theta0, alpha * theta0])


def _guess(p):
    return lift(jnp.asarray(_section_guess(p)), p)


def _accepts(g):
    """The long gait: its step time nearer τ_long(κ) than the short root's π/ω."""
    kappa = float(g.params["hip_stiffness"])
    tau_long, tau_short = step_time_small_angle(kappa), math.pi / math.sqrt(1.0 + kappa)
    return abs(float(g.step_times[0]) - tau_long) < abs(float(g.step_times[0]) - tau_short)


system = HybridSystem(
    flow=flow,
    guard=simplest_system.guard,  # heel strike φ = 2θ crossing up, armed after the mid-stance scuff
    reset=reset,
    fall=fall,
    state_names=NAMES,
)

model = Model(
    name=info.name,
    system=system,
    section=PostImpactSection(chart, lift, ("theta", "theta_dot")),
    geometry=geometry,
    parts=Parts(gait_quantities=GAIT_QUANTITIES, small_angle=small_angle, pre_impact_rate=pre_impact_rate),
    **info.fields(long=(_guess, _accepts, _section_guess)),
)
