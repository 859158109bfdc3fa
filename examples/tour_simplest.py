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
# # The simplest walker, end to end
#
# Garcia et al.'s *simplest walker*: a point-mass hip on two massless legs, walking down a
# slope γ. Its state after each heel strike is (θ, θ̇, φ, φ̇): θ the stance leg's angle from
# the slope's normal, φ the angle between the legs; time is dimensionless (in units of
# √(l/g)). This notebook finds a gait, reads its multipliers, continues it in the slope
# through its period doubling, follows the cascade one level further, and maps a basin of
# attraction. Each cell is a call of the public API; the printed numbers are this run's.

# %%
import math

import numpy as np

import gaitcycle as gc

model = gc.models.simplest
print(model.info.title)
print({p.name: p.default for p in model.info.params})

# %% [markdown]
# ## A gait
#
# A gait is a fixed point of the stride map P (heel strike to heel strike). `find_gait`
# starts from the model's catalogued guess for the *long* (period-1, stable) gait and solves
# P(z) = z by damped Newton with the exact Jacobian.

# %%
gait = gc.find_gait(model, gait="long", params={"slope": 0.009})
print("post-impact state (theta, theta_dot, phi, phi_dot):", np.round(gait.state, 7))
print("period (dimensionless):", round(gait.period, 6))
print("residual |P(z) - z|:", f"{gait.residual:.1e}")

# %% [markdown]
# ## Multipliers
#
# The eigenvalues of DP at the gait. Two are trivial (the reset fixes φ = 2θ and the
# section removes a direction): they are reported apart. The nontrivial pair decides
# stability: here a complex pair of modulus about 0.59, inside the unit circle.

# %%
print("nontrivial:", np.round(gait.multipliers, 5))
print("|mu|:", np.round(np.abs(gait.multipliers), 5))
print("trivial:", np.round(gait.trivial_multipliers, 12))
print("stable:", gait.stable)

# %% [markdown]
# A walk of a few strides from a slightly perturbed start comes back to the gait; the
# distance shrinks by about |μ| per stride.

# %%
start = gait.state + np.array([0.002, 0.0, 0.004, 0.0])
walk = gc.simulate(model, start, gait.params, 8)
distance = np.abs(np.asarray(walk.post_impact) - gait.state).max(axis=1)
print("max-norm distance to the gait after each strike:")
print(np.array2string(distance, formatter={"float_kind": lambda v: f"{v:.1e}"}))

# %% [markdown]
# ## Continuation in the slope
#
# Pseudo-arclength continuation of the gait in γ. The nontrivial multipliers leave the unit
# circle through −1: a **period doubling**, located and bracketed.

# %%
from gaitcycle.families import ContinuationOptions, GaitProblem, PseudoArclength, cascade, continuation

problem = GaitProblem(model, "slope", params={"slope": 0.009}, gait="long")
options = ContinuationOptions(p_max=0.0165, ds=2e-3, ds_max=2e-3, max_points=40)
branch = continuation(problem, PseudoArclength(), options)
print(len(branch.param), "gaits on the branch, slope", branch.param.min(), "to", round(branch.param.max(), 6))
for sp in branch.special_points:
    print(sp.kind, "at slope", round(sp.param, 7), "bracket", np.round(sp.bracket, 7))

# %%
import matplotlib.pyplot as plt

rho = np.abs(branch.multipliers).max(axis=1)
fig, ax = plt.subplots(figsize=(5, 3))
ax.plot(branch.param, rho, ".-")
ax.axhline(1.0, color="0.5", lw=0.8)
ax.set_xlabel("slope γ (rad)")
ax.set_ylabel("max |μ| (dimensionless)")
fig.tight_layout()

# %% [markdown]
# ## The cascade
#
# `cascade` switches onto the period-2 branch at the doubling and continues it; its own
# multipliers pass −1 again further on (period 4), as the cascade to chaos goes on.
# Here one switch (depth 1) keeps the notebook short.

# %%
levels = cascade(problem, PseudoArclength(), ContinuationOptions(p_max=0.0175, ds=2e-3, ds_max=2e-3, max_points=40),
                 depth=1)
for b in levels:
    pds = b.special("period-doubling")
    print(f"period {b.orbit.shape[1]}: slope {b.param.min():.6f} .. {b.param.max():.6f};",
          "period doubling at", [round(s.param, 6) for s in pds])

# %% [markdown]
# ## A basin of attraction
#
# Starts on a 12 × 12 grid of (θ, θ̇) around the gait on the section (φ = 2θ, φ̇ from the
# gait), each walked up to 40 strides: labelled by the gait it reaches, or as a fall. The
# simplest walker's basin is famously thin: most of the square falls.

# %%
from gaitcycle.families.basin import BasinGrid, compute_basin

grid = BasinGrid(("theta", "theta_dot"), (0.18, -0.24), (0.22, -0.16), (12, 12))
basin = compute_basin(model, grid, params={"slope": 0.009}, steps=40, workers=0)
print(sorted(basin.counts().items()))
ds = basin.to_dataset()  # an xarray Dataset: labels, strides taken, fall step, end states

# %%
fig, ax = plt.subplots(figsize=(4, 3.2))
ds["label"].T.plot.imshow(ax=ax, cmap="cividis", add_colorbar=False)
ax.plot(gait.state[0], gait.state[1], "w*", ms=10)
ax.set_xlabel("θ (rad)")
ax.set_ylabel("θ̇ (rad per unit time)")
ax.set_title("label: 0 the long gait, -1 fell")
fig.tight_layout()
