"""What a model says about itself, readable without JAX: parameters, catalogued gaits, titles.

``Param`` (a named parameter with unit, default and valid range) and ``GaitEntry`` (a
catalogued gait) are the pieces a model is declared with. ``ModelInfo`` is the model's
description as ``gaitcycle models`` prints it: name, title, citation, state names,
parameters and the catalogued gaits (``GaitInfo``: period k, description, seed values).
The built-in models' descriptions live in ``models/_catalogue.py``, from which the models
themselves are built on first use, so listing them imports no JAX (this module imports
nothing beyond the standard library).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import UsageError

__all__ = ["GaitEntry", "GaitInfo", "ModelInfo", "Param", "Parts"]


@dataclass(frozen=True)
class Param:
    """A named model parameter with unit, default and valid range ``low < value < high``.

    ``closed`` says which ends are allowed: "" (open), "low", "high" or "both".
    ``angle=True`` lets the CLI accept a ``deg`` suffix.
    """

    name: str
    default: float
    unit: str
    doc: str
    low: float = -math.inf
    high: float = math.inf
    closed: str = ""
    angle: bool = False
    symbol: str = ""
    hint: str = ""

    def check(self, value: float) -> None:
        if not math.isfinite(value):
            raise UsageError(f"parameter {self.name} = {value!r} is not a finite number", f"give {self.name} a value in {self.range_text}")
        lo_ok = value >= self.low if self.closed in ("low", "both") else value > self.low
        hi_ok = value <= self.high if self.closed in ("high", "both") else value < self.high
        if not (lo_ok and hi_ok):
            lb = "[" if self.closed in ("low", "both") else "("
            rb = "]" if self.closed in ("high", "both") else ")"
            msg = f"parameter {self.name} = {value:g} {self.unit} is outside its valid range {lb}{self.low:g}, {self.high:g}{rb}"
            if self.hint:
                msg += f": {self.hint}"
            raise UsageError(msg, "see `gaitcycle models` for the valid ranges")

    @property
    def range_text(self) -> str:
        lb = "[" if self.closed in ("low", "both") else "("
        rb = "]" if self.closed in ("high", "both") else ")"
        return f"{lb}{self.low:g}, {self.high:g}{rb}"


@dataclass(frozen=True)
class GaitEntry:
    """A catalogued gait: period k, a guess, and how to recognise and reach it.

    ``guess(params) -> full state``. ``accepts(gait) -> bool``, given the found ``Gait``
    (its ``step_times``, ``state`` and ``params``), tells this gait from its neighbours,
    so that Newton landing on another gait is not reported as this one; ask it through
    ``entry.admits(gait)``. The older forms ``accepts(step_times, state)`` and
    ``accepts(step_times, state, params)`` (told apart by their number of positional
    parameters) still work, deprecated. ``seed`` holds parameter values where ``guess`` is accurate; when
    Newton fails from the guess at the requested parameters, the gait is continued
    from the seed to them (natural continuation, secant predictor).

    ``section_guess(params) -> z`` (optional) is the same guess in section coordinates,
    computed on the host (Python floats or numpy; no JAX program), where ``guess(params)``
    is its lift ``ℓ(z)``: ``find_gait`` then starts Newton from z itself, so that a warm
    process runs no program for the guess (a guess that needs concrete values, such as
    one that calls ``float`` on a parameter, cannot be one compiled program).
    """

    k: int
    guess: Callable[[dict], Any]
    accepts: Callable[[Any, Any], bool] | None = None
    seed: Mapping[str, float] = field(default_factory=dict)
    doc: str = ""
    section_guess: Callable[[dict], Any] | None = None

    def admits(self, gait) -> bool:
        """Whether the found ``gait`` is this catalogued gait: ``accepts(gait)`` (True without ``accepts``)."""
        if self.accepts is None:
            return True
        n = _positional_count(self.accepts)
        if n == 1:
            return bool(self.accepts(gait))
        if n == 2:
            return bool(self.accepts(gait.step_times, gait.state))
        return bool(self.accepts(gait.step_times, gait.state, gait.params))


def _positional_count(fn) -> int:
    """Positional parameters of ``fn`` (3 for ``*args`` or an unreadable signature: the fullest legacy form)."""
    import inspect

    try:
        ps = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return 3
    if any(q.kind is q.VAR_POSITIONAL for q in ps):
        return 3
    return sum(q.kind in (q.POSITIONAL_ONLY, q.POSITIONAL_OR_KEYWORD) for q in ps)


@dataclass(frozen=True)
class GaitInfo:
    """A catalogued gait as described: period ``k``, ``doc``, and the ``seed`` values where its guess holds."""

    k: int
    doc: str = ""
    seed: Mapping[str, float] = field(default_factory=dict)

    def entry(self, guess: Callable[[dict], Any], accepts: Callable | None = None,
              section_guess: Callable[[dict], Any] | None = None) -> GaitEntry:
        """The ``GaitEntry`` of this gait, given how to guess and recognise it (and, optionally,
        the guess in section coordinates on the host: ``GaitEntry.section_guess``)."""
        return GaitEntry(self.k, guess, accepts=accepts, seed=dict(self.seed), doc=self.doc,
                         section_guess=section_guess)


@dataclass(frozen=True)
class ModelInfo:
    """A model's description: what ``gaitcycle models`` prints, and what a ``Model`` is built from.

    ``Model.info`` gives it for any model; a built-in model's is known before the model is
    built (``gaitcycle.models.describe_models``). ``fields(**gaits)`` gives the keyword
    arguments of ``Model`` (and of ``Walker.model``, less ``name``) that come from it, given
    each catalogued gait's ``(guess, accepts)``. ``domains``: for a model with several domains,
    each one's ``(name, state names, event)`` in the order of the cycle (empty for one domain;
    ``state_names`` are then domain 0's). ``units``: the unit of ``"time"`` and of each state
    coordinate, by name, as figures label their axes ("1" for a dimensionless quantity, as the
    simplest walker's time in units of √(l/g)); a name not listed is taken as an angle (rad,
    and rad per time unit for its ``_dot``), see ``ModelInfo.unit``.
    """

    name: str
    title: str
    citation: str
    state_names: tuple[str, ...]
    params: tuple[Param, ...]
    gaits: Mapping[str, GaitInfo] = field(default_factory=dict)
    fall_text: str = ""
    domains: tuple[tuple[str, tuple[str, ...], str], ...] = ()
    units: Mapping[str, str] = field(default_factory=dict)

    def unit(self, name: str) -> str:
        """The unit of ``"time"`` or of a state coordinate: as listed in ``units``, else s for time,
        rad for a coordinate and rad per time unit for a velocity ``<name>_dot``."""
        if name in self.units:
            return self.units[name]
        if name == "time":
            return "s"
        if name.endswith("_dot"):
            base, t = self.unit(name[:-4]), self.unit("time")
            return f"{base} per unit time" if t == "1" else (f"1/{t}" if base == "1" else f"{base}/{t}")
        return "rad"

    @classmethod
    def of(cls, model) -> "ModelInfo":
        """The description of a built ``Model``."""
        doms = model.system.domains
        domains = tuple((d.name, tuple(d.state_names), d.event) for d in doms) if len(doms) > 1 else ()
        return cls(model.name, model.title, model.citation, tuple(model.state_names), tuple(model.params),
                   {k: GaitInfo(e.k, e.doc, dict(e.seed)) for k, e in model.gaits.items()}, model.fall_text, domains,
                   dict(model.units))

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The configuration coordinates q of a state x = (q, q̇): the first half of ``state_names``."""
        return self.state_names[: len(self.state_names) // 2]

    def fields(self, **gaits: tuple) -> dict:
        """``title``, ``citation``, ``params``, ``fall_text``, ``units`` and ``gaits`` (``GaitEntry``\\ s built
        from ``gaits[name] = (guess, accepts)`` or ``(guess, accepts, section_guess)``; every catalogued
        gait, and no other, must be given)."""
        if set(gaits) != set(self.gaits):
            raise ValueError(f"model {self.name!r}: gaits given {sorted(gaits)}, catalogued {sorted(self.gaits)}")
        return dict(title=self.title, citation=self.citation, params=self.params, fall_text=self.fall_text,
                    units=dict(self.units), gaits={k: g.entry(*gaits[k]) for k, g in self.gaits.items()})


class Parts(Mapping):
    """A model's own named pieces beyond its hybrid system, read-only: ``parts.name`` or ``parts["name"]``.

    Functions of (x, p), other systems of the same walker, or data, for the analyses
    written for that model (e.g. ``gaitcycle.models.torso3.parts.ground_reaction``).
    """

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, Any] = (), /, **more: Any):
        object.__setattr__(self, "_items", {**dict(items), **more})

    def __getattr__(self, name: str):
        if name.startswith("__") or name == "_items":
            raise AttributeError(name)
        try:
            return self._items[name]
        except KeyError:
            raise AttributeError(f"no part {name!r}; the parts are: {', '.join(self._items) or 'none'}") from None

    def __setattr__(self, name, value):
        raise AttributeError("Parts is read-only")

    def __getitem__(self, name: str):
        return self._items[name]

    def __iter__(self):
        return iter(self._items)

    def __len__(self):
        return len(self._items)

    def __dir__(self):
        return sorted(self._items)

    def __reduce__(self):
        return (Parts, (self._items,))

    def __repr__(self):
        return f"Parts({', '.join(self._items)})"
