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
# # The compass gait and the three papers' methods
#
# The compass-gait biped (two rigid legs, a hip mass, in Freidovich et al.'s coordinates
# q = (q1, q2)), then one short call for each paper that gaitcycle reproduces:
#
# - Makarenkov: the simplest walker's gait bifurcating from the zero-slope family
#   (a Melnikov-type Theorem 5.1);
# - Freidovich, Mettin, Shiriaev & Spong: gaits found by a reduced search over virtual
#   holonomic constraints (VHC);
# - Fridman, Aoustin & Plestan: the heavy-torso three-link biped, its 1-D Poincaré map and
#   the bound on its impact coefficient δ.
#
# `gaitcycle reproduce all` prints every printed number of the three papers against these
# computations, with verdicts; the pages under *Papers* explain each difference.

# %%
import math

import numpy as np

import gaitcycle as gc

compass = gc.models.compass
print(compass.info.title)
for p in compass.info.params:
    print(f"  {p.name:12s} {p.default:8.4g} {p.unit}")

# %% [markdown]
# ## The compass gait
#
# Its stable gait at the slope 2.87° (Freidovich et al. (29) print q(0+) = (0.21689, −0.31708),
# q̇(0+) = (−1.08428, −0.39728)), found by shooting: damped Newton on the stride map.

# %%
gait = gc.find_gait(compass, gait="stable", params={"slope": math.radians(2.87)})
print("q(0+), qdot(0+):", np.round(gait.state, 5))
print("step time (s):", round(gait.period, 6))
print("|multipliers|:", np.round(np.abs(gait.multipliers), 5), "stable:", gait.stable)

# %% [markdown]
# ## Freidovich et al.: the reduced search
#
# Along a virtual holonomic constraint q2 = φ(q1) the walker's motion reduces to a
# second-order equation in θ = q1 with an integral of motion; a gait is a root of a scalar
# function of the constraint's parameters (Prop. 1). Newton on it from a rough guess finds the
# same stable gait without shooting the full 4-D system (`vhc.search` scans for every root).

# %%
from gaitcycle.theory import vhc

slope = compass.make_params({"slope": math.radians(2.87)})
cycle = vhc.newton(compass, (0.2, -1.0), 0, params=slope)  # Newton on (28) in (a, b) = (theta(0), theta_dot(0))
print("reduced search: q(0+), qdot(0+) =", np.round(cycle.state, 5), " step time", round(cycle.period, 6), "s")
print("reduced search vs shooting, max difference:", f"{np.abs(np.asarray(cycle.state) - gait.state).max():.1e}")

# %% [markdown]
# ## Makarenkov: the simplest walker from the zero-slope family
#
# At slope 0 the simplest walker has a one-parameter family of periodic motions; for a small
# slope ε a gait bifurcates from the member θ0 where the bifurcation function has a simple
# zero, and the sign of λ* decides its stability (Theorem 5.1). `melnikov` computes the
# function on the family, its zero θ0, the multiplier ρ there and λ*, by forward-mode
# autodiff through the integrator (`simplest_melnikov.analyse` adds every printed
# intermediate quantity of the paper).

# %%
import jax.numpy as jnp

from gaitcycle.theory import scaled_walker as sw
from gaitcycle.theory import simplest_melnikov as sm
from gaitcycle.theory.melnikov import melnikov

T1, T2 = sw.period_roots()[:2]  # periods of the zero-slope family's members (4.6)
alpha = float(sw.alpha(T2))  # the long family: omega = alpha theta
result = melnikov(sm.walker_map, sm.walker_family, (0.5, 1.0, 1.5), {"alpha": jnp.asarray(alpha)})
zero = result.zeros[0]
print("T2 =", round(T2, 6), "(printed 3.81209), alpha(T2) =", round(alpha, 6), "(printed -1.0452)")
print("theta0 =", round(zero.s0, 7), "(printed 0.970956)")
print("rho =", np.round(np.real(zero.rho), 6), "(printed 0.48626)")
print("lambda* =", round(float(zero.lambda_star), 4), "< 0: the bifurcating gait is stable for small slopes")

# %% [markdown]
# ## Fridman et al.: the heavy-torso biped
#
# A three-link biped whose torso is held by a virtual constraint; the closed loop reduces to a
# 1-D Poincaré map in Q = q̇1(0)², with a fixed point Q* and a stability coefficient δ.
# The printed model does not determine every inertia; `reading_params` picks one physically
# valid reading (see *Papers → Fridman et al.*). Its printed δ = 0.8377 is below the bound
# that (39) implies for any physical model, so no reading reproduces every printed number.

# %%
from gaitcycle.theory import torso3 as t3

reading = t3.reading_params("impact", 0.0406)
prediction = t3.predict(reading)  # the 1-D map's fixed point and its coefficient, (37)-(39)
print("fixed point Q* ((rad/s)^2):", round(float(prediction["Q_star"]), 4), "(printed 2.4408)")
print("delta:", round(float(prediction["delta"]), 4), "(printed 0.8377)")
bound = t3.delta_bound(t3.params())
print("lowest delta any physical model allows:", round(bound["delta_min"], 4),
      "; the printed 0.8377 possible:", bound["printed_possible"])
