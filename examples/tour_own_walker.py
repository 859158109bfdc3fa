# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A walker of your own, from its energies
#
# A walker that gaitcycle does not ship is given by *where its masses are*. From the
# positions of point masses, `gaitcycle.mechanics.point_masses` writes the kinetic energy
# T(q, q̇) and the potential V(q), and `planar_walker` derives the swing-phase equations
# M(q) q̈ + C(q, q̇) q̇ + G(q) = 0 and the plastic impact map by autodiff. Here we write the
# compass-gait biped this way (two legs with a point mass each, a hip mass) and check the
# result against the built-in `gc.models.compass`, whose equations are the paper's closed
# forms. `examples/user_walker.py` does the same for a compass gait with a torso, as a file
# that `gaitcycle cycle --model-file` reads.

# %%
import math

import jax.numpy as jnp
import numpy as np

import gaitcycle as gc
from gaitcycle import DOWN, UP, Crossing, Guard, PostImpactSection
from gaitcycle.mechanics import planar_walker, point_masses
from gaitcycle.models import GaitEntry, Param

# %% [markdown]
# ## Geometry
#
# Extended coordinates qe = (q1, q2, x0, y0): the stance and swing legs' angles from the
# vertical and the stance foot's position. The foot is free here: the swing phase pins it,
# the impact needs it free.

# %%
def positions(qe, p):
    q1, q2, foot = qe[0], qe[1], qe[2:]
    up1 = jnp.stack([-jnp.sin(q1), jnp.cos(q1)])  # along the stance leg, foot to hip
    down2 = jnp.stack([jnp.sin(q2), -jnp.cos(q2)])  # along the swing leg, hip to foot
    hip = foot + p["leg_length"] * up1
    return jnp.stack([foot + p["a"] * up1, hip, hip + p["b"] * down2])


def masses(p):
    return jnp.stack([p["leg_mass"], p["hip_mass"], p["leg_mass"]])


def swing_foot(qe, p):
    q1, q2, foot = qe[0], qe[1], qe[2:]
    hip = foot + p["leg_length"] * jnp.stack([-jnp.sin(q1), jnp.cos(q1)])
    return hip + p["leg_length"] * jnp.stack([jnp.sin(q2), -jnp.cos(q2)])


def relabel(q, p):
    return jnp.stack([q[1], q[0]])  # after the strike the legs swap names


kinetic, potential = point_masses(positions, masses, gravity="gravity")

# %% [markdown]
# ## Guard, section, parameters, a first guess
#
# The strike: the swing foot reaches the slope, q1 + q2 + 2γ crosses zero downward, **armed**
# only once the swing leg has passed the stance leg (q2 − q1 crosses up), so that the foot's
# scuffing at mid-stance is never taken for a strike. The post-impact section has the
# coordinates (q1, q̇1, q̇2); q2 = −q1 − 2γ there.

# %%
guard = Guard(lambda x, p: x[0] + x[1] + 2.0 * p["slope"], DOWN,
              armed_after=(Crossing(lambda x, p: x[1] - x[0], UP),))
section = PostImpactSection(lambda x, p: jnp.stack([x[0], x[2], x[3]]),
                            lambda z, p: jnp.stack([z[0], -z[0] - 2.0 * p["slope"], z[1], z[2]]),
                            ("q1", "q1_dot", "q2_dot"))


def fall(x, p):
    return jnp.abs(x[0] + p["slope"]) - 0.5 * jnp.pi  # the hip reached the ground


params = (
    Param("hip_mass", 10.0, "kg", "hip mass", low=0.0),
    Param("leg_mass", 5.0, "kg", "leg mass", low=0.0),
    Param("a", 0.5, "m", "foot to leg mass", low=0.0),
    Param("b", 0.5, "m", "leg mass to hip", low=0.0),
    Param("leg_length", 1.0, "m", "leg length", low=0.0),
    Param("gravity", 9.81, "m/s^2", "gravity", low=0.0),
    Param("slope", math.radians(2.87), "rad", "ground slope", low=-0.5, high=0.5, angle=True),
)
gaits = {"walk": GaitEntry(1, lambda p: jnp.stack([0.22, -0.22 - 2.0 * p["slope"], -1.1, -0.4]),
                           doc="a rough guess near the stable gait")}

walker, model = planar_walker("my_compass", kinetic=kinetic, potential=potential, swing_foot=swing_foot,
                              relabel=relabel, coordinates=("q1", "q2"), guard=guard, params=params,
                              section=section, fall=fall, gaits=gaits, title="Compass gait from its energies",
                              fall_text="the hip reached the ground")
print(model.name, "with parameters", [p.name for p in model.info.params])

# %% [markdown]
# ## Its gait, against the built-in compass gait
#
# `find_gait` takes the new model as it takes a built-in one. The derived mass matrix,
# gravity terms and impact map are the closed forms up to rounding, so the gait and its
# multipliers agree with the built-in model's.

# %%
mine = gc.find_gait(model, gait="walk")
builtin = gc.find_gait(gc.models.compass, gait="stable", params={"slope": math.radians(2.87)})
print("from the energies: ", np.round(mine.state, 6), " step time", round(mine.period, 6), "s")
print("built-in compass:  ", np.round(builtin.state, 6), " step time", round(builtin.period, 6), "s")
print("max state difference:", f"{np.abs(mine.state - builtin.state).max():.1e}")
print("|multipliers|:", np.round(np.sort(np.abs(mine.multipliers)), 5), "vs",
      np.round(np.sort(np.abs(builtin.multipliers)), 5))

# %% [markdown]
# ## Everything else works on it too
#
# A heavier hip, continued with the same API as a built-in model (here three natural steps
# of the hip mass; `gaitcycle.families.continuation` gives the whole branch).

# %%
for hip_mass in (10.0, 12.0, 14.0):
    g = gc.find_gait(model, guess=mine.state, params={"hip_mass": hip_mass})
    print(f"hip mass {hip_mass:4.1f} kg: step time {g.period:.5f} s, max |mu| {np.abs(g.multipliers).max():.4f}")
