"""The kneed passive walker (McGeer 1990; Hsu Chen 2007): point feet, a straight stance leg, a swing
leg of thigh and shank with a free knee, as a two-domain hybrid system.

**Links and masses** (Hsu Chen's model; lengths in m, masses in kg). Each leg is a shank
of length l_s = a1 + b1 (a point mass m_s at a1 from the foot, b1 below the knee) and a
thigh of length l_t = a2 + b2 (a point mass m_t at a2 above the knee, b2 below the hip);
the leg length is L = l_s + l_t. A point mass m_H sits at the hip. The slope is γ
(downhill positive, walking towards +x), gravity g.

**Coordinates.** Absolute angles from the vertical, measured as in the compass gait
(``models/_compass.py``): q1 the stance leg, q2 the swing thigh, q3 the swing shank. With
the stance foot at (x₀, y₀), e(θ) = (sin θ, −cos θ) pointing from the hip towards a foot,

    stance shank mass = foot − a1 e(q1),          stance thigh mass = foot − (l_s + a2) e(q1),
    hip   = foot − L e(q1),
    swing thigh mass = hip + b2 e(q2),            knee = hip + l_t e(q2),
    swing shank mass = knee + b1 e(q3),           swing foot = knee + l_s e(q3).

Nothing is written in closed form: the kinetic energy Σ ½ mᵢ |ṙᵢ|² and the potential
g Σ mᵢ yᵢ of these five points (extended coordinates q_e = (q, x₀, y₀)) go to
``gaitcycle.mechanics``, which derives both domains' Euler–Lagrange equations, the knee
lock (``mechanics.chain.JointLock``) and the heel strike (``mechanics.impact``).

**Domains.**

0. *knee free* (x = (q1, q2, q3, q̇1, q̇2, q̇3), three links pinned at the stance foot),
   until the **knee strike**: the knee angle κ = q2 − q3 (positive while the shank trails
   the thigh, bent) comes back to zero. **Guard rule:** κ crossing DOWN, *armed after κ
   has crossed KNEE_ARMING = 0.01 rad UP (the knee has bent) and then φ = q2 − q1 has
   crossed zero UP (the thigh has passed the stance leg)*. A stride starts with the knee
   straight (κ = 0, κ̇ = 0, the legs just relabelled), so κ = 0 at t = 0 is not the
   strike. The first arming surface is κ − 0.01, not κ itself: κ leaves zero
   tangentially (κ ≈ ½ κ̈ t²), so a crossing of κ itself at t = 0 has no derivative (its
   implicit-function tangent would divide by κ̇ = 0; the engine takes it as zero), while
   κ − 0.01 is crossed transversally, about 0.02 s into the stride.
   The second makes the knee strike happen with the swing leg in front (for the
   catalogued gait the thigh passes the stance leg at t ≈ 0.20 s, the knee strikes at
   t ≈ 0.35 s with φ ≈ 0.32 rad), which domain 1's guard relies on. Reset: the **knee
   lock**, a plastic impact that adds the constraint q2 − q3 = 0 (``JointLock``), into
   domain 1's x = (q1, q2, q̇1, q̇2).
1. *knee locked* (two links, the swing leg straight), until the **heel strike**: the swing
   foot's height above the slope is L (cos(q1 + γ) − cos(q2 + γ)) = 2 L sin(s/2) sin(φ/2),
   s = q1 + q2 + 2γ, φ = q2 − q1, as for the compass gait. **Guard rule:** s crossing DOWN,
   *with no arming crossing*. The compass's arming (φ crossed UP) has happened already, in
   domain 0: domain 1 starts with φ > 0 and s > 0 (the locked leg in front, its foot above
   the slope), so the first DOWN crossing of s is the foot reaching the slope in front. A
   locked leg that swings back behind the stance leg (φ crossing DOWN) is a fall, and so is
   a knee strike with the thigh already back behind it (the engine ends a domain entered
   with its fall predicate positive with FELL). Reset:
   the plastic heel strike of the straight-legged walker (``mechanics.impact``, the old
   stance foot leaves the ground), then the relabelling (q1, q2) ↦ (q2, q1, q1) into
   domain 0 with the new swing knee unlocked and straight (q3 = q2, q̇3 = q̇2).

**Fall** (negative while upright; the engine counts a fall when it crosses zero upward).
In both domains the hip reaching the slope, |q1 + γ| − π/2; in domain 0 also a knee
hyperextension, −κ − KNEE_HYPEREXTENSION (the stop would hold a knee that starts to
hyperextend; such a start is refused, not walked); in domain 1 also the locked swing leg
swinging back behind the stance leg, −φ.

**Scuffing: ignored, as in the literature (McGeer 1990; Hsu Chen 2007).** The swing
foot's height above the slope (``foot_clearance``) is not a guard and not a fall: only
the heel strike of domain 1 ends a stride, and a foot that passes below the slope on the
way is not stopped. This walker's catalogued gait does not need the rule: after lift-off
its foot stays above the slope, by about 1.7 cm at the dip before the knee strike
(tests/test_kneed.py checks both the rule and the clearance; docs/kneed.md gives where
along the slope the gait's foot first goes below the slope). A scuff cannot be made a fall
with the engine as it is: the fall surface is watched at the integrator's step ends only,
so a foot that dips below the slope and back within one step is missed (the first
version of this model did that, and missed a 1.2 mm scuff), and whether a stride counted
as a fall would depend on the step sizes.

**Section.** The post-heel-strike set in domain-0 coordinates: q2 = −q1 − 2γ (the new
swing foot on the slope), q3 = q2, q̇3 = q̇2 (the knee straight and unlocked), with section
coordinates z = (q1, q̇1, q̇2).

The parameters (units, defaults, valid ranges) and the catalogued gait are in
``_catalogue.KNEED`` (readable without JAX); this module builds the model from it.
"""

import jax.numpy as jnp

from ..hybrid.section import PostImpactSection
from ..hybrid.system import DOWN, UP, Crossing, Domain, Guard, MultiDomainSystem
from ..mechanics import Walker, point_masses
from ..mechanics.chain import JointLock
from ._catalogue import KNEED as info
from .base import Model

(FREE, NAMES, KNEE_STRIKE), (LOCKED, LOCKED_NAMES, HEEL_STRIKE) = info.domains  # names, states, events

KNEE_ARMING = 0.01  # rad: the knee-strike guard is armed once the knee has bent this far
KNEE_HYPEREXTENSION = 1e-3  # rad: a free knee more than this past straight has started the wrong way


def _e(theta):
    return jnp.stack([jnp.sin(theta), -jnp.cos(theta)])  # unit vector from the hip towards a foot


def _lengths(p):
    shank, thigh = p["a1"] + p["b1"], p["a2"] + p["b2"]
    return shank, thigh, shank + thigh


def positions(qe, p):
    """Stance shank mass, stance thigh mass, hip, swing thigh mass, swing shank mass (knee free);
    qe = (q1, q2, q3, x0, y0)."""
    q1, q2, q3, foot = qe[0], qe[1], qe[2], qe[3:]
    shank, thigh, L = _lengths(p)
    hip = foot - L * _e(q1)
    knee = hip + thigh * _e(q2)
    return jnp.stack([foot - p["a1"] * _e(q1), foot - (shank + p["a2"]) * _e(q1), hip,
                      hip + p["b2"] * _e(q2), knee + p["b1"] * _e(q3)])


def masses(p):
    return jnp.stack([p["shank_mass"], p["thigh_mass"], p["hip_mass"], p["thigh_mass"], p["shank_mass"]])


def joints(q, p):
    """Hip, knee and swing foot (knee free, stance foot at the origin): a (3, 2) array."""
    shank, thigh, L = _lengths(p)
    hip = -L * _e(q[0])
    knee = hip + thigh * _e(q[1])
    return jnp.stack([hip, knee, knee + shank * _e(q[2])])


def swing_foot(qe, p):
    return qe[3:] + joints(qe[:3], p)[2]


def unlock(q):
    """Knee-locked coordinates (q1, q2) (any trailing foot coordinates kept) into knee-free ones, q3 = q2."""
    return jnp.concatenate([q[:2], q[1:2], q[2:]])


def positions_locked(qe, p):
    return positions(unlock(qe), p)


def swing_foot_locked(qe, p):
    return swing_foot(unlock(qe), p)


def relabel(q, p):
    """Heel strike: the old swing leg is the new stance leg, the old stance leg the new swing leg,
    its knee straight: (q1, q2) ↦ (q2, q1, q1)."""
    return jnp.stack([q[1], q[0], q[0]])


def lock_constraint(q, p):
    return q[1:2] - q[2:3]  # c(q) = q2 − q3 = 0: the shank in line with the thigh


def reduce_locked(q, p):
    return q[:2]  # (q1, q2, q3) ↦ (q1, q2) on q3 = q2


kinetic, potential = point_masses(positions, masses, "gravity")
kinetic_locked, potential_locked = point_masses(positions_locked, masses, "gravity")
walker_free = Walker(kinetic, potential, swing_foot, relabel, NAMES[:3])  # relabel unused: domain 0 ends at the lock
walker_locked = Walker(kinetic_locked, potential_locked, swing_foot_locked, relabel, LOCKED_NAMES[:2])
knee_lock = JointLock(walker_free.stance, lock_constraint, reduce_locked)
heel_strike_reset = walker_locked.reset()


def knee_angle(x, p):
    return x[1] - x[2]  # κ = q2 − q3: positive while the knee is bent


def heel_strike(x, p):
    return x[0] + x[1] + 2.0 * p["slope"]  # s = q1 + q2 + 2γ: the strike branch of the foot height


def _hip_down(x, p):
    return jnp.abs(x[0] + p["slope"]) - 0.5 * jnp.pi  # hip on the slope


def foot_clearance(x, p, domain: int):
    """Height of the swing foot above the slope, in domain ``domain``'s state x."""
    q = x[:3] if domain == 0 else unlock(x[:2])
    foot = joints(q, p)[2]
    return jnp.sin(p["slope"]) * foot[0] + jnp.cos(p["slope"]) * foot[1]  # along the slope's normal (downhill +x)


def legs_cross(x, p):
    return x[1] - x[0]  # φ = q2 − q1: positive with the swing thigh (or locked leg) in front of the stance leg


def fall_free(x, p):
    """Negative while upright (knee free): the hip above the slope, the knee not hyperextended."""
    return jnp.maximum(_hip_down(x, p), -knee_angle(x, p) - KNEE_HYPEREXTENSION)


def fall_locked(x, p):
    """Negative while upright (knee locked): the hip above the slope, the swing leg in front."""
    return jnp.maximum(_hip_down(x, p), -legs_cross(x, p))


def knee_bent(x, p):
    return knee_angle(x, p) - KNEE_ARMING  # the arming surface: the knee bent past KNEE_ARMING


knee_strike_guard = Guard(knee_angle, DOWN, armed_after=(Crossing(knee_bent, UP), Crossing(legs_cross, UP)))
heel_strike_guard = Guard(heel_strike, DOWN)

knee_free = Domain(walker_free.flow(), knee_strike_guard, knee_lock, fall_free, NAMES, FREE, KNEE_STRIKE)
knee_locked = Domain(walker_locked.flow(), heel_strike_guard, heel_strike_reset, fall_locked, LOCKED_NAMES, LOCKED,
                     HEEL_STRIKE)
system = MultiDomainSystem((knee_free, knee_locked))


def lift(z, p):
    q2 = -z[0] - 2.0 * p["slope"]
    return jnp.stack([z[0], q2, q2, z[1], z[2], z[2]])


def chart(x, p):
    return jnp.stack([x[0], x[3], x[4]])


section = PostImpactSection(chart, lift, ("q1", "q1_dot", "q2_dot"))


def geometry(x, p, domain: int):
    """The walker as drawn (world coordinates, stance foot at the origin), in either domain:
    the same keys and polyline sizes in both."""
    q = x[:3] if domain == 0 else unlock(x[:2])
    qe = jnp.concatenate([q, jnp.zeros(2, dtype=q.dtype)])
    stance_shank, stance_thigh, hip, thigh_mass, shank_mass = positions(qe, p)
    _, knee, foot = joints(q, p)
    stance_knee = -(p["a1"] + p["b1"]) * _e(q[0])
    zero = jnp.zeros(2, dtype=q.dtype)
    return {"stance_leg": jnp.stack([zero, stance_knee, hip]), "swing_leg": jnp.stack([hip, knee, foot]),
            "hip": hip[None], "knee": knee[None], "stance_shank_mass": stance_shank[None],
            "stance_thigh_mass": stance_thigh[None], "swing_thigh_mass": thigh_mass[None],
            "swing_shank_mass": shank_mass[None], "swing_foot": foot[None]}


_LITERATURE = (0.1877, -1.1014, -0.0399)  # Hsu Chen's post-heel-strike (q1, q1_dot, q2_dot), her stable gait


def _section_guess(p):
    import numpy as np

    return np.asarray(_LITERATURE, dtype=np.float64)


def _guess(p):
    return lift(jnp.asarray(_LITERATURE, dtype=float), p)


def _walks(gait):
    """A real step: the legs apart at the heel strike (not the legs-together degenerate root)."""
    return float(gait.state[0]) > 0.02


model = Model(
    name=info.name,
    system=system,
    section=section,
    geometry=geometry,
    **info.fields(period1=(_guess, _walks, _section_guess)),
)
