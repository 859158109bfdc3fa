"""What a walker model is: a hybrid system, its section, named parameters and gait guesses."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp

from ..errors import UsageError
from ..hybrid.system import HybridSystem
from ..hybrid.section import Section
from ..mechanics.walker import builds_models

__all__ = ["Param", "Model", "GaitEntry"]


@dataclass(frozen=True)
class GaitEntry:
    """A catalogued gait: period k, a guess, and how to recognise and reach it.

    ``guess(params) -> full state``. ``accepts(step_times, state) -> bool`` (or
    ``accepts(step_times, state, params)``, if it takes three arguments) tells this
    gait from its neighbours, so that Newton landing on another gait is not reported
    as this one. ``seed`` holds parameter values where ``guess`` is accurate; when
    Newton fails from the guess at the requested parameters, the gait is continued
    from the seed to them (natural continuation, secant predictor).
    """

    k: int
    guess: Callable[[dict], Any]
    accepts: Callable[[Any, Any], bool] | None = None
    seed: Mapping[str, float] = field(default_factory=dict)
    doc: str = ""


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


@builds_models  # Walker.model builds this class; mechanics does not import models
@dataclass(frozen=True, eq=False)
class Model:
    """A walker: hybrid system, post-impact section, parameters and catalogued gaits.

    ``gaits`` maps a gait name to its ``GaitEntry``.
    ``check`` is an optional extra validation of the whole parameter set (e.g. a + b = l).
    """

    name: str
    title: str
    citation: str
    system: HybridSystem
    section: Section
    params: tuple[Param, ...]
    gaits: Mapping[str, GaitEntry] = field(default_factory=dict)
    check: Callable[[dict], None] | None = None
    fall_text: str = ""
    geometry: Callable[[Any, dict], dict] | None = None
    """``geometry(x, params) -> {name: (k, 2) array}``: the walker's links as polylines in
    world coordinates (x forward, y up) with the stance foot at the origin, including the
    key ``"swing_foot"`` (a (1, 2) array: where the next stance foot lands). Used by the
    animation and the report; optional."""

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.system.state_names

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        known = ", ".join(p.name for p in self.params)
        raise UsageError(f"model {self.name!r} has no parameter {name!r}; its parameters are: {known}", "see `gaitcycle models`")

    def make_params(self, overrides: Mapping[str, float] | None = None, **kw) -> dict:
        """Validated parameter pytree: defaults updated by ``overrides`` and keywords."""
        values = {p.name: float(p.default) for p in self.params}
        if overrides is not None and not isinstance(overrides, Mapping):
            raise UsageError(f"params must be a mapping of parameter names to numbers, got {type(overrides).__name__}",
                             f"e.g. params={{{self.params[0].name!r}: {self.params[0].default!r}}}" if self.params else "")
        for name, v in {**(overrides or {}), **kw}.items():
            if not isinstance(name, str):
                raise UsageError(f"parameter names must be strings, got {name!r}", "see `gaitcycle models`")
            self.param(name)
            try:
                if isinstance(v, (str, bytes, complex)) or getattr(v, "shape", ()) not in ((), (1,)):
                    raise TypeError
                values[name] = float(v.item() if hasattr(v, "item") else v)
            except (TypeError, ValueError):
                raise UsageError(f"parameter {name} must be a real number, got {v!r}", f"e.g. {name}={values[name]!r}") from None
        for p in self.params:
            p.check(values[p.name])
        if self.check is not None:
            self.check(values)
        return {k: jnp.asarray(v, dtype=float) for k, v in values.items()}

    def guess(self, gait: str, params: dict):
        """Full-state guess for a catalogued gait."""
        if gait not in self.gaits:
            known = ", ".join(self.gaits) or "none"
            raise UsageError(f"model {self.name!r} has no catalogued gait {gait!r}; known: {known}", "see `gaitcycle models`")
        return jnp.asarray(self.gaits[gait].guess(params), dtype=float)
