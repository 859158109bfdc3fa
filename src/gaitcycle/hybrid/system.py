"""Hybrid systems: a flow, a guard with an arming rule, a reset and a fall predicate.

A hybrid system with one mode (a walker after relabelling the legs) is

    ẋ = f(x, p)            while the guard is not triggered,
    x⁺ = Δ(x⁻, p)          when the armed guard h(x, p) crosses zero in its direction.

**Arming.** A walker's stride starts *on* the guard (the swing foot is on the ground
just after the strike) and its swing foot passes the ground at mid-stance (scuffing)
without striking. A guard therefore carries an explicit arming rule: a sequence of
crossings, each a surface and a direction, that must happen in order before the guard
itself is watched. The stride is integrated phase by phase, one phase for each arming
crossing and one for the guard, so a crossing at t = 0 or during scuffing can never be
taken for the strike. A crossing is counted only when the surface value goes from the
"before" side (or zero) strictly to the "after" side, and the first such passage in time
is the event, inside an integration step too (a dip through and back); a tangency that
touches zero and turns back is not a crossing (``hybrid.crossing``).

**Falls.** ``fall(x, p)`` is a scalar that is negative while the walker is upright;
the stride stops with status FELL when it crosses zero upward, in any phase.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx

__all__ = ["Crossing", "Guard", "HybridSystem", "UP", "DOWN"]

UP = +1  #: surface value goes from negative to positive
DOWN = -1  #: surface value goes from positive to negative

Params = Any  # a pytree of arrays


def _check_direction(direction, name):
    if direction not in (UP, DOWN):
        raise ValueError(f"{name}: direction must be UP (+1) or DOWN (-1), got {direction!r}")


class Crossing(eqx.Module):
    """A zero crossing of ``surface(x, p)`` in ``direction`` (UP or DOWN)."""

    surface: Callable = eqx.field(static=True)
    direction: int = eqx.field(static=True)

    def __check_init__(self):
        if not callable(self.surface):
            raise ValueError(f"Crossing: surface must be callable, got {self.surface!r}")
        _check_direction(self.direction, "Crossing")


class Guard(eqx.Module):
    """The strike surface h(x, p) = 0, its crossing direction and its arming rule.

    ``armed_after`` lists the crossings that must happen, in order, before the guard
    is watched. ``Guard.rearming(h, UP)`` is the common walker rule: armed after h
    has crossed in the opposite direction, i.e. after the foot has left the ground
    side it started on.
    """

    surface: Callable = eqx.field(static=True)
    direction: int = eqx.field(static=True)
    armed_after: tuple[Crossing, ...] = eqx.field(static=True, default=())

    def __check_init__(self):
        if not callable(self.surface):
            raise ValueError(f"Guard: surface must be callable, got {self.surface!r}")
        _check_direction(self.direction, "Guard")
        for c in self.armed_after:
            if not isinstance(c, Crossing):
                raise ValueError(f"Guard: armed_after must hold Crossing objects, got {c!r}")

    @classmethod
    def rearming(cls, surface: Callable, direction: int) -> "Guard":
        """Guard armed once ``surface`` has crossed in the direction opposite to ``direction``."""
        return cls(surface, direction, (Crossing(surface, -direction),))

    @property
    def phases(self) -> tuple[Crossing, ...]:
        return (*self.armed_after, Crossing(self.surface, self.direction))


class HybridSystem(eqx.Module):
    """One-mode hybrid system ``(f, guard, Δ, fall)`` with parameters an explicit pytree.

    ``flow(x, p) -> ẋ``, ``reset(x_minus, p) -> x_plus`` and ``fall(x, p) -> scalar``
    are pure functions of ``(state, params)`` that work under jit, vmap and jacfwd.
    """

    flow: Callable = eqx.field(static=True)
    guard: Guard = eqx.field(static=True)
    reset: Callable = eqx.field(static=True)
    fall: Callable | None = eqx.field(static=True, default=None)
    state_names: tuple[str, ...] = eqx.field(static=True, default=())

    def __check_init__(self):
        for name in ("flow", "reset"):
            if not callable(getattr(self, name)):
                raise ValueError(f"HybridSystem: {name} must be callable")
        if not isinstance(self.guard, Guard):
            raise ValueError(f"HybridSystem: guard must be a Guard, got {self.guard!r}")
        if self.fall is not None and not callable(self.fall):
            raise ValueError("HybridSystem: fall must be callable or None")

    @property
    def dim(self) -> int:
        return len(self.state_names)
