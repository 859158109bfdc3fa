"""The spring-loaded inverted pendulum runner (Blickhan 1989; Seyfarth, Geyer, Günther & Blickhan 2002).

A point mass m on a massless spring leg of rest length l0 and stiffness k, under gravity
g. World coordinates: x forward, y up, the ground at y = 0, the stride's origin at (0, 0)
below the apex it starts from. No losses anywhere, so the system energy

    E = ½ m (ẋ² + ẏ²) + m g y + ½ k (l0 − r)²      (the spring term only in stance)

is constant along the whole motion. It is a parameter through a reference apex:
E = m (g h0 + ½ v0²), the energy of an apex at height h0 with forward speed v0 (the
defaults h0 = 1 m, v0 = 5 m/s are Seyfarth et al.'s). Continuation and basins in speed
vary v0.

**Domains** (a directed cycle; a stride goes apex → apex):

0. *descent* — ballistic flight from the apex, state x = (x, y, ẋ, ẏ):
   ẍ = 0, ÿ = −g. The leg is held at the angle of attack α0 from the horizontal, its foot
   at (x + l0 cos α0, y − l0 sin α0). Ends at **touchdown**, the foot reaching the ground:
   h = y − l0 sin α0 crossing DOWN. No arming: a stride starts at an apex above the
   touchdown height with ẏ = 0, so h falls from positive values; a flight that starts on
   the touchdown height moving up (ẏ > 0) rises first and touches down on the way back,
   and one that starts below it never touches down and falls (tests/test_slip.py).
   Reset Δ0 (lossless): the foot is placed at x_f = x + l0 cos α0 on the ground, and
   the mass is written in polar coordinates about it, d = (x − x_f, y) = r (−cos θ, sin θ),
   θ the leg's angle from the backward horizontal (α0 at touchdown, π/2 at mid-stance,
   about π − α0 at take-off). On the guard r = l0 and θ = α0 exactly, so Δ0 writes them so
   (only its values on the guard enter the stride map and its Jacobian), and

       ṙ = −ẋ cos α0 + ẏ sin α0,   θ̇ = (ẋ sin α0 + ẏ cos α0) / l0.

1. *stance* — spring-mass dynamics about the foot, state (r, θ, ṙ, θ̇, x_f), from the
   Lagrangian L = ½ m (ṙ² + r² θ̇²) − m g r sin θ − ½ k (l0 − r)²:

       r̈ = r θ̇² − g sin θ + (k / m)(l0 − r),     θ̈ = −(2 ṙ θ̇ + g cos θ) / r,     ẋ_f = 0.

   Ends at **take-off**, the leg back at its rest length while extending: h = r − l0
   crossing UP, **armed after ṙ has crossed zero UP** (the leg has passed its maximal
   compression), so the touchdown state r = l0 is not taken for a take-off at t = 0.
   Arming on h itself (h crossing DOWN) would not do: touchdown leaves h = 0 only up to
   rounding, and a start at h = −1e−17 is already on the far side, so that crossing would
   never be seen and the leg would never take off. At touchdown ṙ < 0 (ẏ < 0 there and
   0 < α0 < π/2). Reset Δ1 to the Cartesian
   flight state: x = x_f − r cos θ, y = r sin θ, ẋ = −ṙ cos θ + r θ̇ sin θ,
   ẏ = ṙ sin θ + r θ̇ cos θ.
2. *ascent* — ballistic flight until the **apex**, ẏ crossing zero DOWN. This is the
   section, not an impact. Its reset Δ2 relabels the stride's origin and places the state
   on the energy level E(p):

       Δ2(x, y, ẋ, ẏ) = (0, y, sgn(ẋ) √(2 (E/m − g y)), 0).

   On a stride Δ2 is the identity but for x ↦ 0: the apex has ẏ = 0, and energy is
   conserved, so ẋ already is √(2 (E/m − g y)) (to the integrator's error, which the
   tests bound from the pre-apex state). Why not ``reset=None``: with the identity, the
   full state would drift in x (x grows by a stride length each stride) and in energy,
   so the full-state Jacobian would carry two unit multipliers (translation in x, the
   energy direction) besides the one of the section, and ``gaitcycle.cycles.gait.multipliers``,
   which takes the n − m smallest full-state eigenvalues as the trivial ones, would take
   the apex map's slope for a trivial multiplier whenever |slope| < 1. With Δ2 the
   full-state stride map P = Δ2 ∘ φ² ∘ Δ1 ∘ φ¹ ∘ Δ0 ∘ φ⁰ has rank one: its eigenvalues
   are the apex map's slope and three exact zeros (the x, ẏ and energy directions), and
   ``lift(chart(Δ2(x))) = Δ2(x)`` holds for every x, so ``Model.check_section`` passes.

**Section.** The apex set at the system energy: z = (y), the apex height,
ℓ(y) = (0, y, √(2 (E/m − g y)), 0), c(x) = (y). "The apex return map is 1-D in apex
height at fixed system energy": y_{i+1} = P(y_i), and its slope is the one nontrivial
multiplier. An apex above the energy's ceiling E / (m g) has no forward speed; ℓ gives
ẋ = 0 there (the runner then touches down standing still and falls back).

**Falls** (``fall(x, p)`` negative while running; the stride is FELL when it crosses zero
upward):
- descent and ascent: the mass reaches the ground, −y. An apex below the touchdown
  height never touches down and ends here; so does a take-off while moving down (ẏ < 0),
  after which no apex follows and the apex map is undefined.
- stance: max(−r sin θ, α0 − θ, −ẋ): the mass reaches the ground, the leg turns back
  behind its touchdown angle (the runner falls back; this is also what happens when θ̇ ≤ 0
  at touchdown, a vertical speed too large for the forward speed, |ẏ| ≥ ẋ tan α0), or the
  runner stops (ẋ ≤ 0). In flight ẋ is constant, so a runner that stops does so in stance.
  Why α0 − θ and not −θ̇: the engine reports a fall when the predicate *crosses* zero
  upward, so a predicate that is already positive when the domain starts is never seen
  (and, inside the max, it would hide the others). Each term here is ≤ 0 at touchdown:
  −l0 sin α0, exactly 0 (Δ0 writes θ = α0), −ẋ < 0; with θ̇ < 0 at touchdown α0 − θ
  becomes positive at once and the stride is FELL (tests/test_slip.py: a runner that
  reverses is a fall, not a gait run backwards).

**Gaits.** Period-1 running (one stance per stride). At the defaults (α0 = 68 deg) an
independent scipy computation (tests/test_slip.py) gives the apex height y* ≈ 0.9403 m
and the slope −0.161; the band where |slope| < 1 runs from a fold (slope 1, where this
gait meets an unstable higher-apex gait) at 66.305 deg to a subcritical period doubling
(slope −1) at 68.854 deg (docs/slip.md). The catalogued guess is that apex height, and away from
α0 = 68 deg the gait is continued from there.

The parameters (units, defaults, valid ranges), the catalogued gait's description and the
title are in ``_catalogue.SLIP`` (readable without JAX); this module builds the model from it.
"""

import jax.numpy as jnp
import numpy as np

from ..hybrid.section import PostImpactSection
from ..hybrid.system import DOWN, UP, Crossing, Domain, Guard, MultiDomainSystem
from ._catalogue import SLIP as info
from .base import Model

FLIGHT_NAMES = info.state_names  # (x, y, x_dot, y_dot)
STANCE_NAMES = ("r", "theta", "r_dot", "theta_dot", "x_foot")


def energy_per_mass(p):
    """E / m = g h0 + ½ v0²: the system energy per unit mass, from the reference apex."""
    return p["gravity"] * p["h0"] + 0.5 * p["v0"] ** 2


def apex_speed(y, p):
    """Forward speed at an apex of height y on the energy level: √(2 (E/m − g y)), 0 above the ceiling."""
    return jnp.sqrt(jnp.maximum(2.0 * (energy_per_mass(p) - p["gravity"] * y), 0.0))


# --------------------------------------------------------------------------- flight (descent and ascent)

def flight_flow(x, p):
    return jnp.stack([x[2], x[3], jnp.zeros_like(x[2]), -p["gravity"] * jnp.ones_like(x[3])])  # ẍ = 0, ÿ = −g


def touchdown(x, p):
    return x[1] - p["leg_length"] * jnp.sin(p["alpha0"])  # foot height y − l0 sin α0


def to_stance(x, p):
    """Δ0: the foot placed at x_f = x + l0 cos α0, the mass in polar coordinates about it (r = l0, θ = α0)."""
    a, l0 = p["alpha0"], p["leg_length"]
    c, s = jnp.cos(a), jnp.sin(a)
    r = l0 * jnp.ones_like(x[0])
    theta = a * jnp.ones_like(x[0])
    return jnp.stack([r, theta, -x[2] * c + x[3] * s, (x[2] * s + x[3] * c) / l0, x[0] + l0 * c])


def apex(x, p):
    return x[3]  # ẏ


def to_apex(x, p):
    """Δ2: the stride's origin moved under the apex, the state placed on the energy level."""
    return jnp.stack([jnp.zeros_like(x[0]), x[1], jnp.sign(x[2]) * apex_speed(x[1], p), jnp.zeros_like(x[3])])


def flight_fall(x, p):
    return -x[1]  # the mass reaches the ground


def flight_energy(x, p):
    """E / m in flight: ½ (ẋ² + ẏ²) + g y."""
    return 0.5 * (x[2] ** 2 + x[3] ** 2) + p["gravity"] * x[1]


# --------------------------------------------------------------------------- stance

def stance_flow(s, p):
    r, theta, r_dot, theta_dot = s[0], s[1], s[2], s[3]
    g, w2 = p["gravity"], p["stiffness"] / p["mass"]
    r_dd = r * theta_dot**2 - g * jnp.sin(theta) + w2 * (p["leg_length"] - r)  # radial Euler–Lagrange equation
    theta_dd = -(2.0 * r_dot * theta_dot + g * jnp.cos(theta)) / r  # d/dt (r² θ̇) = −g r cos θ
    return jnp.stack([r_dot, theta_dot, r_dd, theta_dd, jnp.zeros_like(s[4])])


def leg_extension(s, p):
    return s[0] - p["leg_length"]  # r − l0: negative while the spring is compressed


def leg_speed(s, p):
    return s[2]  # ṙ: crosses zero upward at maximal compression


def to_flight(s, p):
    """Δ1: Cartesian flight state of the mass, d = r (−cos θ, sin θ) from the foot."""
    r, theta, r_dot, theta_dot, xf = s
    c, sn = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([xf - r * c, r * sn, -r_dot * c + r * theta_dot * sn, r_dot * sn + r * theta_dot * c])


def stance_velocity_x(s, p):
    return -s[2] * jnp.cos(s[1]) + s[0] * s[3] * jnp.sin(s[1])  # ẋ = −ṙ cos θ + r θ̇ sin θ


def stance_fall(s, p):
    height = s[0] * jnp.sin(s[1])
    turned_back = p["alpha0"] - s[1]
    return jnp.maximum(jnp.maximum(-height, turned_back), -stance_velocity_x(s, p))  # ground, falls back, stops


def stance_energy(s, p):
    """E / m in stance: ½ (ṙ² + r² θ̇²) + g r sin θ + (k / 2m)(l0 − r)²."""
    r = s[0]
    return (0.5 * (s[2] ** 2 + r**2 * s[3] ** 2) + p["gravity"] * r * jnp.sin(s[1])
            + 0.5 * p["stiffness"] / p["mass"] * (p["leg_length"] - r) ** 2)


descent = Domain(flight_flow, Guard(touchdown, DOWN), to_stance, flight_fall, FLIGHT_NAMES, "descent", "touchdown")
stance = Domain(stance_flow, Guard(leg_extension, UP, armed_after=(Crossing(leg_speed, UP),)), to_flight, stance_fall, STANCE_NAMES, "stance",
                "take-off")
ascent = Domain(flight_flow, Guard(apex, DOWN), to_apex, flight_fall, FLIGHT_NAMES, "ascent", "apex")
system = MultiDomainSystem(domains=(descent, stance, ascent))

ENERGY = (flight_energy, stance_energy, flight_energy)  # E / m in each domain's state


# --------------------------------------------------------------------------- section, geometry, gait

def lift(z, p):
    y = z[0]
    return jnp.stack([jnp.zeros_like(y), y, apex_speed(y, p), jnp.zeros_like(y)])


def chart(x, p):
    return x[1:2]


section = PostImpactSection(chart, lift, ("y",))


def geometry(x, p, domain):
    """The leg (foot → mass), the mass and the foot in world coordinates, in every domain.

    In flight the leg is drawn at its angle of attack, its foot where it will land;
    ``"next_origin"`` (read at the apex) is the point under the mass, the next stride's origin.
    """
    if domain == 1:
        xf = x[4]
        foot = jnp.stack([xf, jnp.zeros_like(xf)])
        mass = jnp.stack([xf - x[0] * jnp.cos(x[1]), x[0] * jnp.sin(x[1])])
    else:
        mass = jnp.stack([x[0], x[1]])
        a, l0 = p["alpha0"], p["leg_length"]
        foot = mass + l0 * jnp.stack([jnp.cos(a), -jnp.sin(a)])
    return {"leg": jnp.stack([foot, mass]), "mass": mass[None], "swing_foot": foot[None],
            "next_origin": jnp.stack([mass[0], jnp.zeros_like(mass[0])])[None]}


APEX_GUESS = 0.9403  # y* / l0 at alpha0 = 68 deg (scipy, tests/test_slip.py), the seed of the catalogued gait


def _section_guess(p):
    return np.array([APEX_GUESS * float(p["leg_length"])])  # host numpy: no JAX program for the guess


def _guess(p):
    return lift(jnp.asarray(_section_guess(p)), p)


model = Model(
    name=info.name,
    system=system,
    section=section,
    geometry=geometry,
    **info.fields(period1=(_guess, None, _section_guess)),
)
