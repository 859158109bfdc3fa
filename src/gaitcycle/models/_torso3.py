"""Three-link biped with a heavy torso under virtual constraints (Fridman, Aoustin & Plestan, model (2)).

Two identical straight legs (mass m, inertia I about their centre of mass, which is
at distance r from the hip, length L) and a torso (mass m3, inertia I3, centre of
mass at r3 above the hip), with one torque Γ1 between torso and stance leg and one
Γ2 between torso and swing leg. Coordinates q = (q1, q2, q3) are the *absolute*
orientations of the stance leg, the swing leg and the torso from the vertical,
counter-clockwise positive, each leg measured along foot → hip, as in the paper.
Walking is towards +x on level ground, so q1 decreases during a step. With the
stance foot at (x₀, y₀), in the extended coordinates q_e = (q, x₀, y₀) of (5)–(6):

    hip          = foot + L (−sin q1, cos q1)
    stance leg G = foot + (L − r) (−sin q1, cos q1)
    swing leg G  = hip + r (sin q2, −cos q2)
    torso G      = hip + r3 (−sin q3, cos q3)
    swing foot   = hip + L (sin q2, −cos q2)

T = Σ ½ mᵢ|ṙ_Gᵢ|² + ½ (I q̇1² + I q̇2² + I3 q̇3²), V = g Σ mᵢ y_Gᵢ, handed to
``gaitcycle.mechanics``, which derives D, H q̇, G of (2) and the passive plastic
impact (5)–(6) with the relabelling q⁺ = (q2⁻, q1⁻, q3⁻) by autodiff. The hip
torques act on the relative angles q1 − q3 and q2 − q3, so B Γ = (Γ1, Γ2, −Γ1 − Γ2)
(the paper's B "of 1 and 0" is for relative coordinates; here 1ᵀB = 0 says the
torques are internal).

**Reference gait (29)–(30).** q_{i,ref}(q1), i = 2, 3, are quartics fixed by
q1(0) = −q1(T) = q1_0; q2(0) = q1(T), q2(T) = q1(0); q3(0) = q3(T) = q3_0; q2 = 0 and
q3 = q3_mid at q1 = 0; q̇1(T) = q̇2(T), q̇3(T) = 0 (slopes 1 and 0 at q1(T)); and the
slopes at q1(0) equal the velocity ratios after the strike from q̇⁻ ∝ (1, 1, 0), so
the surface y = 0 is invariant under the impact (``reference_coefficients``). The
hip torques zero y = (q2 − q2ref, q3 − q3ref) by input–output linearisation with
ÿ = −k_p y − k_d ẏ (``mechanics.virtual_constraints``).

**Guard rule.** The swing foot height is L (cos q1 − cos q2) = 2 L sin(s/2) sin(φ/2),
s = q1 + q2, φ = q2 − q1. The reference passes q1 = q2 = 0 at mid-stance, where both
factors vanish together: the legs are side by side and the foot grazes the ground
(the paper: "touches the ground without impact"). So, as for the compass gait: armed
once φ has crossed UP (the swing leg has passed the stance leg); the strike is s
crossing DOWN.

**Fall.** The biped falls back: q̇1 crosses zero upward (σ = f_σ q̇1 reaches zero and
the stance leg turns back; waiting for q1 to return to q1_0 would first meet the
mid-stance zero of s going backwards, which the guard would take for a strike).
``system`` treats the contact as bilateral (only falling back ends a step; R_N is a
diagnostic). ``system_unilateral`` also ends a step when the stance foot loses contact:
the vertical reaction R_N = M (g + ÿ_G) becomes negative, or the horizontal one
R_T = M ẍ_G exceeds μ_f R_N (Coulomb friction, μ_f = ``friction``).

**Section.** The post-impact set s = 0: z = (q1, q3, q̇1, q̇2, q̇3), q2 = −q1; the full
state Jacobian has one trivial multiplier (zero).

**Parameters.** The paper prints m = 0.4 kg, I = 0.406 kg·m², r = 0.215 m, L = 0.68 m,
m3 = 10 kg, but neither I3 nor r3. I = 0.406 exceeds what a 0.4 kg, 0.68 m leg can
have (a mass on the segment with its centre at r from one end has I ≤ m r (L − r) =
0.0400 kg·m²; 0.0406 exceeds it only slightly). I3 and r3 are identified in two
readings (``theory.torso3.identify``, docs/torso3.md): from the printed step time and
fixed point ("tq", near-singular), or from the printed impact ratios ("impact"). The
default is the impact reading with I = 0.0406, the only physically valid one.

The parameters (units, defaults, valid ranges), the catalogued gaits' descriptions and the
title are in ``_catalogue.TORSO3`` (readable without JAX); this module builds the model from it.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp

from ..hybrid.section import PostImpactSection
from ..hybrid.system import DOWN, UP, Crossing, Guard
from ..mechanics import Walker, point_masses
from ..mechanics.virtual_constraints import outputs, polynomial, polyval, tracking_control
from ..mechanics.zero_dynamics import ZeroDynamics
from . import _catalogue
from ._catalogue import TORSO3 as info
from ..errors import UsageError
from .base import Model
from .info import Parts

NAMES = info.coordinates


def _up(a):
    return jnp.stack([-jnp.sin(a), jnp.cos(a)])


def positions(qe, p):
    """Centres of mass of stance leg, swing leg and torso; qe = (q1, q2, q3, x0, y0)."""
    q1, q2, q3, foot = qe[0], qe[1], qe[2], qe[3:]
    hip = foot + p["L"] * _up(q1)
    return jnp.stack([foot + (p["L"] - p["r"]) * _up(q1), hip - p["r"] * _up(q2), hip + p["r3"] * _up(q3)])


def masses(p):
    return jnp.stack([p["m"], p["m"], p["m3"]])


def inertias(p):
    return jnp.stack([p["I"], p["I"], p["I3"]])


def swing_foot(qe, p):
    hip = qe[3:] + p["L"] * _up(qe[0])
    return hip - p["L"] * _up(qe[1])


def relabel(q, p):
    return jnp.stack([q[1], q[0], q[2]])  # the legs swap roles; the torso keeps its angle


def input_matrix(q, p):
    """B: Γ1 acts on q1 − q3, Γ2 on q2 − q3 (torques of the torso on each leg)."""
    return jnp.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]], dtype=jnp.result_type(q, float))


kinetic, potential = point_masses(
    positions, masses, gravity="g", angles=lambda qe, p: qe[:3], inertias=inertias
)
walker = Walker(kinetic, potential, swing_foot, relabel, NAMES, input_matrix=input_matrix)


def total_mass(p):
    return 2.0 * p["m"] + p["m3"]


def com(q, p):
    """Centre of mass (x_G, y_G) with the stance foot at the origin."""
    r = positions(walker.extend(q), p)
    return masses(p) @ r / total_mass(p)


# -- the reference gait (29) -------------------------------------------------------------
def impact_ratios(p):
    """(q̇2⁺/q̇1⁺, q̇3⁺/q̇1⁺, J) after the strike at q1(T) with q̇⁻ ∝ (1, 1, 0), J = q̇1⁺/q̇1⁻ (34)."""
    th0 = p["q1_0"]
    x_minus = jnp.stack([-th0, th0, p["q3_0"], -1.0, -1.0, 0.0])
    x_plus = walker.reset()(x_minus, p)
    return x_plus[4] / x_plus[3], x_plus[5] / x_plus[3], -x_plus[3]


def reference_coefficients(p):
    """Rows (a2, a3): coefficients a_{i0..i4} of (29) from the conditions of Section IV.A."""
    th0 = p["q1_0"]
    thT = -th0
    r2, r3, _ = impact_ratios(p)
    a2 = polynomial([(th0, thT), (0.0, 0.0), (thT, th0)], [(thT, 1.0), (th0, r2)])
    a3 = polynomial([(th0, p["q3_0"]), (0.0, p["q3_mid"]), (thT, p["q3_0"])], [(thT, 0.0), (th0, r3)])
    return jnp.stack([a2, a3])


def reference(theta, p):
    """(q2ref(q1), q3ref(q1)) of (30)."""
    return jax.vmap(polyval, (0, None))(reference_coefficients(p), theta)


def _gravity(p):
    return p["g"]


def _bounds(p):
    return p["q1_0"], -p["q1_0"]


def tracking_outputs(x, p):
    """(y, ẏ) of (30): y = (q2 − q2ref(q1), q3 − q3ref(q1))."""
    return outputs(reference_coefficients(p), x)


@functools.cache
def zero_dynamics() -> ZeroDynamics:
    """The reduced model (31) of this biped (``mechanics.zero_dynamics.ZeroDynamics``), built on the first call.

    Its quadrature tables are device arrays: creating them when the model is built would
    start the JAX backend for every command that only looks at the model."""
    return ZeroDynamics(walker, reference_coefficients, com, total_mass, _gravity, _bounds)


control = tracking_control(walker, reference_coefficients)
closed_loop_flow = walker.flow(control)


# -- guard, fall, section ----------------------------------------------------------------
def legs_cross(x, p):
    return x[1] - x[0]  # φ = q2 − q1


def heel_strike(x, p):
    return x[0] + x[1]  # s = q1 + q2


def foot_height(x, p):
    return p["L"] * (jnp.cos(x[0]) - jnp.cos(x[1]))


def reactions(x, p):
    """(R_N, R_T) = (M (g + ÿ_G), M ẍ_G): the vertical and horizontal forces on the stance foot in
    the closed loop, from one evaluation of the closed-loop flow. The unilateral fall needs both at
    every evaluation, inside the stride loop's crossing search: computed apart, each carried its
    own copy of the flow (the walk kernel's program was 10 times the bilateral one's)."""
    q, qd = x[:3], x[3:]
    qdd = closed_loop_flow(x, p)[3:]

    def acceleration(i):  # the i-th coordinate of the centre of mass, differentiated twice in time
        grad, hess_qd = jax.jvp(jax.grad(lambda q_: com(q_, p)[i]), (q,), (qd,))
        return grad @ qdd + hess_qd @ qd

    M = total_mass(p)
    return M * (p["g"] + acceleration(1)), M * acceleration(0)


def ground_reaction(x, p):
    """Vertical force R_N = M (g + ÿ_G) on the stance foot in the closed loop."""
    return reactions(x, p)[0]


def falls_back(x, p):
    return x[3]  # q̇1 crosses zero upward: σ = f_σ q̇1 has reached zero and the stance leg turns back


def lifts_off(x, p):
    return -ground_reaction(x, p) / (total_mass(p) * p["g"])


def tangential_reaction(x, p):
    """Horizontal force R_T = M ẍ_G on the stance foot in the closed loop (friction must supply it)."""
    return reactions(x, p)[1]


def contact_violation(x, p):
    """max(−R_N, (|R_T| − μ_f R_N)/√(1 + μ_f²)) / (M g): negative while the stance foot holds
    (unilateral, Coulomb friction with coefficient μ_f = p["friction"]), positive once it lifts
    off or slips. The second term is the signed distance to the edge of the friction cone, so
    the event stays well scaled for any μ_f (a large μ_f leaves only the lift-off)."""
    RN, RT = reactions(x, p)
    mu = p["friction"]
    return jnp.maximum(-RN, (jnp.abs(RT) - mu * RN) / jnp.sqrt(1.0 + mu**2)) / (total_mass(p) * p["g"])


def fall(x, p):
    """Bilateral contact: only falling back ends a step; a negative R_N is a diagnostic."""
    return falls_back(x, p)


def fall_unilateral(x, p):
    """Unilateral contact: falling back, lift-off (R_N < 0) or slip (|R_T| > μ_f R_N) ends the step.

    Both parts are negative while walking, so their maximum crosses zero upward at the first
    failure; which one it was is read off the end state (``theory.torso3.closed_loop``)."""
    return jnp.maximum(falls_back(x, p), contact_violation(x, p))


guard = Guard(heel_strike, DOWN, armed_after=(Crossing(legs_cross, UP),))


def lift(z, p):
    return jnp.stack([z[0], -z[0], z[1], z[2], z[3], z[4]])


def chart(x, p):
    return jnp.stack([x[0], x[2], x[3], x[4], x[5]])


section = PostImpactSection(chart, lift, ("q1", "q3", "q1_dot", "q2_dot", "q3_dot"))


def gait_guess(p):
    """The zero dynamics' fixed point (37), lifted onto the constraint surface."""
    a = zero_dynamics().analyse(p)
    th0 = p["q1_0"]
    return jnp.concatenate([jnp.stack([th0, -th0, p["q3_0"]]), a["qdot_0"]])


IDENTIFIED = _catalogue.TORSO3_IDENTIFIED  # (reading, I) -> (I3, r3); see models/_catalogue.py
I_PRINTED = _catalogue.TORSO3_I_PRINTED
I_DEFAULT = _catalogue.TORSO3_I_DEFAULT
READING_DEFAULT = _catalogue.TORSO3_READING_DEFAULT
I3_ID, R3_ID = IDENTIFIED[(READING_DEFAULT, I_DEFAULT)]
FRICTION = _catalogue.TORSO3_FRICTION
PARAMS = info.params


def _check(v):
    if not v["r"] < v["L"]:
        raise UsageError(f"r = {v['r']:g} m must be below L = {v['L']:g} m (the leg's centre of mass is on the leg)",
                         f"give r below {v['L']:g} m, or a longer leg L")


def geometry(x, p):
    """Legs and torso as drawn by the animation and the report (stance foot at the origin)."""
    qe = jnp.concatenate([x[:3], jnp.zeros(2)])
    hip = p["L"] * _up(qe[0])
    foot = swing_foot(qe, p)
    top = hip + 2.0 * p["r3"] * _up(qe[2])
    return {"stance_leg": jnp.stack([jnp.zeros(2), hip]), "swing_leg": jnp.stack([hip, foot]),
            "stance_torso": jnp.stack([hip, top]), "hip": hip[None], "swing_foot": foot[None]}


_fields = walker.model_fields(
    info.name,
    guard=guard,
    section=section,
    fall=fall,
    check=_check,
    control=control,
    geometry=geometry,
    **info.fields(nominal=(gait_guess, None)),
)
system = _fields["system"]
#: the same closed loop with unilateral contact: lift-off or slip ends the step (``fall_unilateral``)
system_unilateral = dataclasses.replace(system, fall=fall_unilateral)

model = Model(
    **_fields,
    parts=Parts(
        zero_dynamics=zero_dynamics, impact_ratios=impact_ratios, reference_coefficients=reference_coefficients,
        tracking_outputs=tracking_outputs, control=control, total_mass=total_mass, ground_reaction=ground_reaction,
        tangential_reaction=tangential_reaction, contact_violation=contact_violation, falls_back=falls_back,
        system_unilateral=system_unilateral, identified=IDENTIFIED,
    ),
)
