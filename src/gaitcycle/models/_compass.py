"""The compass-gait biped (Goswami, Thuilot & Espiau 1998), as in Freidovich, Mettin, Shiriaev & Spong.

Two straight legs of length l = a + b joined at the hip: a point mass m_H at the hip
and a point mass m on each leg, at distance a from the foot (b from the hip). The
ground has slope ψ (downhill positive, walking towards +x). Coordinates q = (q1, q2)
are the absolute angles of the stance and swing leg from the vertical, both measured
the same way, so that with the stance foot at (x₀, y₀)

    hip         = foot + l (−sin q1, cos q1)
    stance mass = foot + a (−sin q1, cos q1)
    swing mass  = hip + b (sin q2, −cos q2)
    swing foot  = hip + l (sin q2, −cos q2)

Nothing below is written in closed form: the kinetic energy Σ ½ mᵢ|ṙᵢ|² and the
potential g Σ mᵢ yᵢ of these points are handed to ``gaitcycle.mechanics``, which
derives the paper's M(q) (p1, p2, p3), V(q) (p4, p5, up to a constant), the
Euler–Lagrange equations (5) and the impact map (3)–(4) (p6, p7), the latter through
extended coordinates (Fridman et al. (5)–(6)). The derivation is symbolic
(``Walker(derivation="symbolic")``: the energies read into SymPy once, common
subexpressions eliminated, emitted as JAX code), so the flow is about the size of its
closed form; the autodiff derivation of the same energies and the closed forms live in
the tests, as the oracles.

**Guard rule.** The swing foot's height above the slope is

    l (cos(q1 + ψ) − cos(q2 + ψ)) = 2 l sin(s/2) sin(φ/2),   s = q1 + q2 + 2ψ,  φ = q2 − q1,

the surface (2) factored into the *strike branch* s = 0 (legs symmetric about the slope
normal) and the *scuffing branch* φ = 0 (legs side by side). A stride starts on s = 0
with the swing foot behind (φ < 0). At mid-stance the foot passes through the ground:
φ crosses zero upward and s crosses zero upward, in either order (for the stable gait
at ψ = 2.87° s comes first). The heel strike is the next zero of s from above with the
foot in front. So: **armed once φ = q2 − q1 has crossed UP (the swing leg has passed
the stance leg); the strike is s = q1 + q2 + 2ψ crossing DOWN.** Both surfaces are
measured from the slope normal, so the rule holds downhill, on level ground and
uphill alike (tests/test_compass.py checks the sign cases).

**Fall.** The hip reaches the slope: |q1 + ψ| = π/2.

**Section.** The post-impact set is s = 0, i.e. q2 = −q1 − 2ψ, with section
coordinates z = (q1, q1_dot, q2_dot); the full-state Jacobian has one trivial
multiplier (zero).

**Gaits.** The paper's problem (10) is the fixed point of this stride map. At
ψ = 2.87° the stable gait (29) is q(0+) ≈ (0.21689, −0.31708), q̇(0+) ≈
(−1.08428, −0.39728); the unstable symmetric gait is the other branch of the energy
relation (22): given (a, b) = (q1(0+), q̇1(0+)), (22) is quadratic in the pre-impact
stance velocity d, and the stable gait takes the root of larger |d|, the unstable gait
the root of smaller |d| (``energy_relation_roots``). Above ψ ≈ 4.4° the stable gait
period-doubles into an asymmetric gait (a fixed point of P², ``gait="asymmetric"``).

The parameters (units, defaults, valid ranges), the catalogued gaits' descriptions and the
title are in ``_catalogue.COMPASS`` (readable without JAX); this module builds the model from it.
"""

import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit
from ..hybrid.system import DOWN, UP, Crossing, Guard
from ..hybrid.section import PostImpactSection
from ..mechanics import Walker, point_masses
from ..mechanics import energy_roots
from ._catalogue import COMPASS as info
from ..errors import UsageError
from .base import Model

NAMES = info.coordinates


def positions(qe, p):
    """Stance-leg mass, hip, swing-leg mass; qe = (q1, q2, x0, y0)."""
    q1, q2, foot = qe[0], qe[1], qe[2:]
    up1 = jnp.stack([-jnp.sin(q1), jnp.cos(q1)])  # foot → hip along the stance leg
    down2 = jnp.stack([jnp.sin(q2), -jnp.cos(q2)])  # hip → foot along the swing leg
    hip = foot + p["leg_length"] * up1
    return jnp.stack([foot + p["a"] * up1, hip, hip + p["b"] * down2])


def masses(p):
    return jnp.stack([p["leg_mass"], p["hip_mass"], p["leg_mass"]])


def swing_foot(qe, p):
    q1, q2, foot = qe[0], qe[1], qe[2:]
    hip = foot + p["leg_length"] * jnp.stack([-jnp.sin(q1), jnp.cos(q1)])
    return hip + p["leg_length"] * jnp.stack([jnp.sin(q2), -jnp.cos(q2)])


def relabel(q, p):
    return jnp.stack([q[1], q[0]])  # the renaming matrix P of (3)


def gravity(p):
    return p["gravity"]


kinetic, potential = point_masses(positions, masses, gravity)
# symbolic (SymPy, generated JAX code): the same M, c, G and impact as autodiff, which tests/test_symbolic.py
# keeps as the oracle; its smaller program took a cold find_gait from 22.9 to 14.8 s (benchmarks/RESULTS.md, session 5)
walker = Walker(kinetic, potential, swing_foot, relabel, NAMES, derivation="symbolic")


def legs_cross(x, p):
    return x[1] - x[0]  # φ = q2 − q1: the scuffing branch of (2)


def heel_strike(x, p):
    return x[0] + x[1] + 2.0 * p["slope"]  # s = q1 + q2 + 2ψ: the strike branch of (2)


def fall(x, p):
    return jnp.abs(x[0] + p["slope"]) - 0.5 * jnp.pi  # hip on the slope


def foot_height(x, p):
    """Swing-foot height above the slope, l (cos(q1 + ψ) − cos(q2 + ψ)), from surface (2)."""
    return p["leg_length"] * (jnp.cos(x[0] + p["slope"]) - jnp.cos(x[1] + p["slope"]))


guard = Guard(heel_strike, DOWN, armed_after=(Crossing(legs_cross, UP),))


def lift(z, p):
    return jnp.stack([z[0], -z[0] - 2.0 * p["slope"], z[1], z[2]])


def chart(x, p):
    return jnp.stack([x[0], x[2], x[3]])


section = PostImpactSection(chart, lift, ("q1", "q1_dot", "q2_dot"))


def energy_relation_roots(a, b, p):
    """The two roots d of the energy relation (22) for post-impact (q1, q̇1) = (a, b), larger |d| first.

    With q⁻ = (c, a), c = −a − 2ψ (8)–(9), the derived reset gives (b, f) = A (d, h);
    its first row fixes h and the second f as linear functions of d, and
    E(c, a, d, h) = E(a, c, b, f) is then quadratic in d. Returns
    ``(roots, f_of_roots)``; NaN where the roots are complex
    (``mechanics.energy_roots.energy_relation_roots`` at these configurations).
    """
    c = -a - 2.0 * p["slope"]
    q_minus = jnp.stack([c, a])
    A = energy_roots.reset_matrix(system.reset, q_minus, p)
    return energy_roots.energy_relation_roots(walker.energy, q_minus, jnp.stack([a, c]), A, b, p)


def branch(state, p) -> int:
    """Which root of (22) a symmetric gait's post-impact state lies on: 0 (larger |d|, stable), 1, or −1."""
    state = np.asarray(state, dtype=np.float64)  # numpy: indexing it runs no program
    # one compiled program kept on disk (a warm process neither traces nor compiles it), not ~100 eager ones;
    # the parameters as a plain dict whatever the caller passed (a Params is another pytree: another program)
    p = {k: np.asarray(v, dtype=np.float64) for k, v in p.items()}
    roots, f = disk_jit(energy_relation_roots, (), (state[0], state[2], p))
    err = np.abs(np.asarray(f) - float(state[3]))
    scale = 1e-6 * (1.0 + abs(float(state[3])))
    if not np.any(err < scale):
        return -1
    return int(np.argmin(err))


def _check(v):
    l, s = v["leg_length"], v["a"] + v["b"]
    if abs(s - l) > 1e-9 * l:
        raise UsageError(f"a + b = {v['a']:g} + {v['b']:g} = {s:g} m must equal leg_length = {l:g} m "
                         "(the leg masses sit on the leg)", f"set b = {l - v['a']:g} or leg_length = {s:g}")


def _guess(z):
    return lambda p: lift(jnp.asarray(z, dtype=float), p)


def _on_branch(i):
    def accepts(gait):
        return branch(gait.state, gait.params) == i

    return accepts


def _asymmetric(g):
    return abs(float(g.step_times[0]) - float(g.step_times[1])) > 1e-3  # its two steps differ


def geometry(x, p):
    """Legs as drawn by the animation and the report (stance foot at the origin)."""
    qe = jnp.concatenate([x[:2], jnp.zeros(2)])
    stance_mass, hip, swing_mass = positions(qe, p)
    foot = swing_foot(qe, p)
    return {"stance_leg": jnp.stack([jnp.zeros(2), hip]), "swing_leg": jnp.stack([hip, foot]),
            "hip": hip[None], "stance_mass": stance_mass[None], "swing_mass": swing_mass[None],
            "swing_foot": foot[None]}


model = Model(
    **walker.model_fields(
        info.name,
        guard=guard,
        section=section,
        fall=fall,
        check=_check,
        geometry=geometry,
        **info.fields(
            stable=(_guess([0.217, -1.084, -0.397]), _on_branch(0)),  # the paper's (29), rounded, as the starting point
            unstable=(_guess([0.203, -1.197, -0.721]), _on_branch(1)),  # the other root of (22), from a scipy solve of (10) at 2.87 deg, rounded
            asymmetric=(_guess([0.2415, -1.1663, -0.1139]), _asymmetric),  # born at the period doubling near 4.4 deg
        ),
    ),
)
system = model.system
