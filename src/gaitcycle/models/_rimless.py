"""The rimless wheel (McGeer 1990; Coleman, Chatterjee & Ruina 1997): the engine's analytic test.

A point mass on massless spokes of length l, 2α apart, rolling down a slope γ.
State x = (θ, θ̇), θ the stance spoke's angle from the vertical, downhill positive.

Flow:     θ̈ = (g/l) sin θ
Guard:    θ = γ + α, crossed UP (the next spoke touches). The stride starts at
          θ = γ − α, 2α below the guard, so no arming is needed.
Reset:    θ⁺ = θ⁻ − 2α,  θ̇⁺ = cos 2α · θ̇⁻   (angular momentum about the new contact)
Fall:     the wheel rolls back to θ = γ − α (it stops and rocks backward).

Closed form: ω* = cot 2α · √(4 (g/l) sin α sin γ), multiplier cos² 2α.

The parameters (units, defaults, valid ranges), the catalogued gaits' descriptions and the
title are in ``_catalogue.RIMLESS`` (readable without JAX); this module builds the model from it.
"""

import math

import jax.numpy as jnp

from ..hybrid.system import UP, Guard, HybridSystem
from ..hybrid.section import PostImpactSection
from ._catalogue import RIMLESS as info
from ..errors import UsageError
from .base import Model


def flow(x, p):
    return jnp.stack([x[1], p["gravity"] / p["leg_length"] * jnp.sin(x[0])])


def next_spoke(x, p):
    return x[0] - (p["slope"] + p["alpha"])


def reset(x, p):
    return jnp.stack([x[0] - 2.0 * p["alpha"], jnp.cos(2.0 * p["alpha"]) * x[1]])


def rolls_back(x, p):
    return (p["slope"] - p["alpha"]) - x[0]


def lift(z, p):
    return jnp.stack([p["slope"] - p["alpha"], z[0]])


def chart(x, p):
    return x[1:]


def fixed_point(p):
    """ω* = cot 2α √(4 (g/l) sin α sin γ) and the multiplier cos² 2α."""
    a, g = p["alpha"], p["slope"]
    w = jnp.sqrt(4.0 * p["gravity"] / p["leg_length"] * jnp.sin(a) * jnp.sin(g)) / jnp.tan(2.0 * a)
    return w, jnp.cos(2.0 * a) ** 2


def geometry(x, p, spokes: int | None = None):
    """Hub and spokes in world coordinates; the stance spoke's foot at the origin."""
    n = spokes or int(round(math.pi / float(p["alpha"])))  # needs concrete params (drawing only)
    hub = p["leg_length"] * jnp.stack([jnp.sin(x[0]), jnp.cos(x[0])])
    angles = x[0] + 2.0 * p["alpha"] * jnp.arange(n)
    tips = hub - p["leg_length"] * jnp.stack([jnp.sin(angles), jnp.cos(angles)], axis=1)
    out = {f"spoke{i}": jnp.stack([hub, tips[i]]) for i in range(n)}
    nxt = hub - p["leg_length"] * jnp.stack([jnp.sin(x[0] - 2.0 * p["alpha"]), jnp.cos(x[0] - 2.0 * p["alpha"])])
    out.update(hip=hub[None], swing_foot=nxt[None])
    return out


def _check(v):
    if v["slope"] >= v["alpha"]:
        raise UsageError(f"slope = {v['slope']:g} rad must be smaller than alpha = {v['alpha']:g} rad: "
                         "otherwise the wheel cannot stand on two spokes and rolls without stepping",
                         f"lower the slope below {v['alpha']:g} rad, or widen alpha")


def _guess(p):
    w, _ = fixed_point(p)
    return lift(jnp.array([1.2 * w]), p)  # energy-balance estimate, perturbed: Newton does the rest


system = HybridSystem(flow=flow, guard=Guard(next_spoke, UP), reset=reset, fall=rolls_back, state_names=info.state_names)

model = Model(
    name=info.name,
    system=system,
    section=PostImpactSection(chart, lift, ("theta_dot",)),
    check=_check,
    geometry=geometry,
    **info.fields(steady=(_guess, None)),
)
