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

**Domains.** A gait with several phases (a knee that locks mid-swing, a runner's stance
and flight) is a directed cycle of domains (COCO's ``hspo`` segments, FROST's domains):

    domain j:  ẋ = f_j(x, p), x ∈ ℝ^{n_j},  until its armed guard h_j crosses;
               then x ↦ Δ_j(x, p) ∈ ℝ^{n_{j+1}}, into domain j + 1 (mod the count).

A ``Domain`` is one of them, with its own state names; a ``MultiDomainSystem`` is the
cycle, and its stride goes once around it, from domain 0 back to domain 0. A domain
whose reset is ``None`` ends at a *section* (a guard crossed without a jump: a runner's
apex, a dummy switch), its state carried over as it is. ``HybridSystem`` is the one-domain
cycle, ``HybridSystem.domains == (Domain(...),)``, and the stride code walks ``domains``
for both, so one implementation serves one domain and many.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx

__all__ = ["Crossing", "Domain", "Guard", "HybridSystem", "MultiDomainSystem", "UP", "DOWN", "identity_reset"]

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


def identity_reset(x, p):
    """The reset of a domain that ends at a section: the state carries over unchanged."""
    return x


def _check_parts(who, flow, guard, reset, fall, state_names):
    for name, fn in (("flow", flow), ("reset", reset)):
        if not callable(fn):
            raise ValueError(f"{who}: {name} must be callable")
    if not isinstance(guard, Guard):
        raise ValueError(f"{who}: guard must be a Guard, got {guard!r}")
    if fall is not None and not callable(fall):
        raise ValueError(f"{who}: fall must be callable or None")
    if not all(isinstance(n, str) for n in state_names):
        raise ValueError(f"{who}: state_names must be strings, got {state_names!r}")


class Domain(eqx.Module):
    """One domain of a hybrid system: ``flow``, ``guard`` (with its arming rule), ``reset``
    into the next domain's state space, ``fall`` and its own ``state_names``.

    ``reset=None`` is the identity (``identity_reset``): the domain ends at a section, a
    guard crossed without a jump, and the next domain must have the same state dimension.
    ``name`` labels the domain and its ending event in simulations (``"knee free"``).
    """

    flow: Callable = eqx.field(static=True)
    guard: Guard = eqx.field(static=True)
    reset: Callable | None = eqx.field(static=True, default=None)
    fall: Callable | None = eqx.field(static=True, default=None)
    state_names: tuple[str, ...] = eqx.field(static=True, default=())
    name: str = eqx.field(static=True, default="")
    event: str = eqx.field(static=True, default="")

    def __check_init__(self):
        _check_parts(f"Domain {self.name!r}", self.flow, self.guard, self.jump, self.fall, self.state_names)

    @property
    def jump(self) -> Callable:
        """The reset as a function, the identity for a section (``reset=None``)."""
        return identity_reset if self.reset is None else self.reset

    @property
    def dim(self) -> int:
        return len(self.state_names)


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
        _check_parts("HybridSystem", self.flow, self.guard, self.reset, self.fall, self.state_names)

    @property
    def dim(self) -> int:
        return len(self.state_names)

    @property
    def domains(self) -> tuple[Domain, ...]:
        """The one domain: this system's flow, guard, reset and fall."""
        return (Domain(self.flow, self.guard, self.reset, self.fall, self.state_names, "stride", "strike"),)


class MultiDomainSystem(eqx.Module):
    """A hybrid system as a directed cycle of domains; a stride goes once around it.

    ``domains[j].reset`` maps domain j's state into domain j + 1's (the last into domain 0's),
    so the state dimensions must chain: ``len`` of what the reset returns is the next
    domain's ``dim`` (checked on first use, where shapes are known). The stride map is
    P = Δ_{J−1} ∘ φ^{J−1} ∘ … ∘ Δ_0 ∘ φ^0, each φ^j the flow of domain j to its armed guard,
    and its Jacobian comes by forward mode through every event time and reset.
    ``state_names`` and ``dim`` are domain 0's (where strides start and end).
    """

    domains: tuple[Domain, ...] = eqx.field(static=True)

    def __check_init__(self):
        if not isinstance(self.domains, tuple) or not self.domains:
            raise ValueError(f"MultiDomainSystem: domains must be a non-empty tuple of Domain, got {self.domains!r}")
        for d in self.domains:
            if not isinstance(d, Domain):
                raise ValueError(f"MultiDomainSystem: domains must hold Domain objects, got {d!r}")
        names = [d.name for d in self.domains]
        if len(set(names)) != len(names) or not all(names):
            raise ValueError(f"MultiDomainSystem: each domain needs a distinct name, got {names!r}")

    @classmethod
    def by_phases(cls, system: HybridSystem, names: tuple[str, ...] = (), events: tuple[str, ...] = ()) -> "MultiDomainSystem":
        """The one-domain ``system`` with each crossing of its arming rule made a domain boundary:
        a section (no reset), then the next phase as a domain of its own, the strike ending the
        last. The same physics as ``system`` in as many domains as its guard has phases, a check
        of the multi-domain engine (``tests/test_multidomain.py``) and a way to time or sample
        a stride phase by phase. ``names`` and ``events`` label the domains and their events."""
        if not isinstance(system, HybridSystem):
            raise ValueError(f"MultiDomainSystem.by_phases: system must be a HybridSystem, got {system!r}")
        phases = system.guard.phases
        n = len(phases)
        names = tuple(names) or tuple(f"phase {j}" for j in range(n))
        events = tuple(events) or tuple(["arming"] * (n - 1) + ["strike"])
        if len(names) != n or len(events) != n:
            raise ValueError(f"MultiDomainSystem.by_phases: the guard has {n} phases, got {len(names)} names "
                             f"and {len(events)} events")
        return cls(tuple(
            Domain(system.flow, Guard(c.surface, c.direction), system.reset if j == n - 1 else None, system.fall,
                   system.state_names, names[j], events[j])
            for j, c in enumerate(phases)))

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.domains[0].state_names

    @property
    def dim(self) -> int:
        return self.domains[0].dim

    @property
    def domain_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.domains)


#: what ``stride`` and everything above it accept as a system
SYSTEM_TYPES = (HybridSystem, MultiDomainSystem)
