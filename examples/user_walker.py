"""A walker that is not built in, defined from its energies alone: a compass gait with a torso.

The compass-gait biped (Goswami et al.; ``gaitcycle.models.compass``) gets an upper
body: a point mass m_T at distance r above the hip, held by a *bisecting hip
mechanism* (as in Wisse, Schwab & van der Helm 2004) at the angle β from the bisector
of the two legs (β < 0 leans forward). The torso adds no coordinate, so the walker
still has q = (q1, q2), but its mass matrix, gravity terms and impact map change, and
all of them are derived from the positions below by ``gaitcycle.mechanics``.

Run it:  python examples/user_walker.py   (under a minute, mostly compilation)

    torso 1 kg at 0.2 m, lean 0 rad, slope 2.87 deg
    state (q1, q2, q1_dot, q2_dot) = +0.227112 -0.327294 -1.077313 -0.434024
    step time 0.766398 s, |multipliers| 0.5410, 0.5410, 0.1078, stable: True

A heavier or longer torso destabilises the gait (2 kg at 0.2 m: a multiplier 4.3).
"""

import math

import jax.numpy as jnp

import gaitcycle as gc
from gaitcycle import DOWN, UP, Crossing, Guard, PostImpactSection
from gaitcycle.mechanics import planar_walker, point_masses
from gaitcycle.models import GaitEntry, Param

# -- geometry: qe = (q1, q2, x0, y0), angles from the vertical, (x0, y0) the stance foot ------


def positions(qe, p):
    q1, q2, foot = qe[0], qe[1], qe[2:]
    up1 = jnp.stack([-jnp.sin(q1), jnp.cos(q1)])
    down2 = jnp.stack([jnp.sin(q2), -jnp.cos(q2)])
    hip = foot + p["leg_length"] * up1
    torso = 0.5 * (q1 + q2) + p["lean"]  # bisecting mechanism: torso angle follows the legs' bisector
    return jnp.stack([
        foot + p["a"] * up1,  # stance-leg mass
        hip,  # hip mass
        hip + p["b"] * down2,  # swing-leg mass
        hip + p["torso_length"] * jnp.stack([-jnp.sin(torso), jnp.cos(torso)]),  # torso mass
    ])


def masses(p):
    return jnp.stack([p["leg_mass"], p["hip_mass"], p["leg_mass"], p["torso_mass"]])


def swing_foot(qe, p):
    q1, q2, foot = qe[0], qe[1], qe[2:]
    hip = foot + p["leg_length"] * jnp.stack([-jnp.sin(q1), jnp.cos(q1)])
    return hip + p["leg_length"] * jnp.stack([jnp.sin(q2), -jnp.cos(q2)])


def relabel(q, p):
    return jnp.stack([q[1], q[0]])  # the legs swap names; the bisector, and so the torso, stays


kinetic, potential = point_masses(positions, masses, gravity="gravity")

# -- guard: the compass gait's rule (see gaitcycle/models/compass.py) ---------------------------
# armed once the swing leg passes the stance leg (q2 - q1 crosses up), strike when
# q1 + q2 + 2 slope crosses down: the swing foot lands in front.
guard = Guard(
    lambda x, p: x[0] + x[1] + 2.0 * p["slope"],
    DOWN,
    armed_after=(Crossing(lambda x, p: x[1] - x[0], UP),),
)


def fall(x, p):
    return jnp.abs(x[0] + p["slope"]) - 0.5 * jnp.pi


section = PostImpactSection(
    lambda x, p: jnp.stack([x[0], x[2], x[3]]),
    lambda z, p: jnp.stack([z[0], -z[0] - 2.0 * p["slope"], z[1], z[2]]),
    ("q1", "q1_dot", "q2_dot"),
)

params = (
    Param("hip_mass", 10.0, "kg", "hip mass", low=0.0),
    Param("leg_mass", 5.0, "kg", "leg mass", low=0.0),
    Param("torso_mass", 1.0, "kg", "torso mass", low=0.0, closed="low"),
    Param("a", 0.5, "m", "foot to leg mass", low=0.0),
    Param("b", 0.5, "m", "leg mass to hip", low=0.0),
    Param("leg_length", 1.0, "m", "leg length", low=0.0),
    Param("torso_length", 0.2, "m", "hip to torso mass", low=0.0),
    Param("lean", 0.0, "rad", "torso angle from the legs' bisector", low=-1.0, high=1.0, angle=True),
    Param("gravity", 9.81, "m/s^2", "gravity", low=0.0),
    Param("slope", math.radians(2.87), "rad", "ground slope", low=-0.5, high=0.5, angle=True),
)

# Without a torso this is the compass gait, whose stable gait at 2.87 deg is known
# (Freidovich et al. (29)); find_gait continues it from torso_mass = 0 when needed.
gaits = {
    "walk": GaitEntry(
        1,
        lambda p: jnp.stack([0.21689, -0.21689 - 2.0 * p["slope"], -1.08428, -0.39728]),
        seed={"torso_mass": 0.0, "slope": math.radians(2.87)},
        doc="the compass gait's stable gait, carried over to the walker with a torso",
    )
}

walker, model = planar_walker(
    "compass_torso",
    kinetic=kinetic,
    potential=potential,
    swing_foot=swing_foot,
    relabel=relabel,
    coordinates=("q1", "q2"),
    guard=guard,
    params=params,
    section=section,
    fall=fall,
    gaits=gaits,
    title="Compass gait with a torso on a bisecting hip mechanism",
    fall_text="the hip reached the ground",
)


def main(**overrides):
    gc.register(model)  # now also `gaitcycle`-visible in this process
    g = gc.find_gait(model, gait="walk", params=overrides)
    p = g.params
    print(f"torso {p['torso_mass']:g} kg at {p['torso_length']:g} m, lean {p['lean']:g} rad, "
          f"slope {math.degrees(p['slope']):.3g} deg")
    print("state (q1, q2, q1_dot, q2_dot) =", " ".join(f"{v:+.6f}" for v in g.state))
    mu = ", ".join(f"{abs(m):.4f}" for m in g.multipliers)
    print(f"step time {g.period:.6f} s, |multipliers| {mu}, stable: {g.stable}")
    return g


if __name__ == "__main__":
    main()
