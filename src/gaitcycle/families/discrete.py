"""A discrete map z ↦ F(z, p) wrapped as a hybrid system, so it runs through the whole engine.

The state is x = (s, z) with a clock s: the flow is ṡ = 1, ż = 0; the guard is
s − 1 crossing UP, and the reset is (s, z) ↦ (0, F(z, p)). One stride is then
exactly one application of F, integrated by diffrax with event location, and the
post-impact section is s = 0 with coordinates z. Maps with known bifurcations give
continuation and detection tests with exact answers, e.g. the quadratic map
F(z) = z² + c (fold at c = 1/4, period doublings at c = −3/4, −5/4, −1.3680989…)
or the delayed logistic map (Neimark–Sacker at r = 2).

    >>> import jax.numpy as jnp
    >>> from gaitcycle.models import Param
    >>> quad = discrete_map_model("quadratic", lambda z, p: z**2 + p["c"], ("z",), (Param("c", 0.0, "", "shift"),))
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp

from ..hybrid.system import UP, Guard, HybridSystem
from ..hybrid.section import PostImpactSection
from ..models.base import GaitEntry, Model, Param

__all__ = ["discrete_map_model"]


def discrete_map_model(
    name: str,
    F: Callable,
    names: tuple[str, ...],
    params: tuple[Param, ...],
    *,
    guess: Callable | None = None,
    title: str = "",
) -> Model:
    """A Model whose stride map is ``F`` (a pure function of (z, params) under jit/vmap/jacfwd).

    ``guess(params) -> z``: a fixed-point guess, catalogued as the gait "fixed".
    """
    if not callable(F):
        raise ValueError(f"discrete_map_model: F must be callable, got {F!r}")
    names = tuple(names)
    if not names:
        raise ValueError("discrete_map_model: names must list at least one coordinate")

    def flow(x, p):
        return jnp.zeros_like(x).at[0].set(1.0)

    def clock(x, p):
        return x[0] - 1.0

    def reset(x, p):
        return jnp.concatenate([jnp.zeros(1), jnp.atleast_1d(F(x[1:], p))])

    def lift(z, p):
        return jnp.concatenate([jnp.zeros(1), jnp.atleast_1d(z)])

    def chart(x, p):
        return x[1:]

    system = HybridSystem(flow=flow, guard=Guard(clock, UP), reset=reset, state_names=("s", *names))
    gaits = {}
    if guess is not None:
        gaits["fixed"] = GaitEntry(1, lambda p: lift(jnp.asarray(guess(p), dtype=float), p), doc="a fixed point of F")
    return Model(
        name=name,
        title=title or f"discrete map {name}",
        citation="",
        system=system,
        section=PostImpactSection(chart, lift, names),
        params=tuple(params),
        gaits=gaits,
    )
