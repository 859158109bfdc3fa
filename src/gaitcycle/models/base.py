"""What a walker model is: a hybrid system, its section, named parameters and gait guesses."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit, keeps_on_disk
from ..errors import UsageError
from ..hybrid.system import HybridSystem
from ..hybrid.section import Section
from ..mechanics.walker import Reset, builds_models
from .info import GaitEntry, ModelInfo, Param, Parts

__all__ = ["Param", "Params", "Model", "GaitEntry", "SectionCheck"]


def _value(v):
    """A parameter value as a float64 array: numpy for a number or a numpy array (building it runs
    no program), as given for a JAX array or a tracer (``replace`` inside a traced function)."""
    return v.astype(np.float64) if isinstance(v, jax.Array) else np.asarray(v, dtype=np.float64)


@jax.tree_util.register_pytree_node_class
class Params(Mapping):
    """A model's parameters, validated once: a frozen mapping name -> float64 array, and a pytree.

    ``Model.make_params`` builds it at the edge (the CLI, ``find_gait``); everything inward
    reads ``p["slope"]`` and passes ``p`` on as one pytree of scalar arrays, never
    re-validating it: ``make_params(p)`` returns a ``Params`` of the same model unchanged.
    ``p.replace(slope=...)`` (or ``model.make_params(p, slope=...)``, which validates the new
    values) gives another. The keys keep the model's parameter order, so the pytree
    structure is the same for every ``Params`` of one model. ``make_params`` holds the values
    as 0-d numpy float64 arrays (building them runs no JAX program; a kernel receives them
    as traced float64 scalars, as it would JAX arrays).
    """

    __slots__ = ("_values", "_model")

    def __init__(self, values: Mapping, model: str = ""):
        object.__setattr__(self, "_values", dict(values))
        object.__setattr__(self, "_model", model)

    def __getitem__(self, key):
        return self._values[key]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __setattr__(self, name, value):
        raise AttributeError("Params is frozen: use p.replace(name=value) or model.make_params(p, name=value)")

    def __repr__(self):
        def show(v):
            try:
                return f"{float(v):.10g}"
            except (TypeError, jax.errors.ConcretizationTypeError):
                return repr(v)

        return f"Params({self._model}: " + ", ".join(f"{k}={show(v)}" for k, v in self._values.items()) + ")"

    @property
    def model(self) -> str:
        """The name of the model that validated these parameters."""
        return self._model

    def replace(self, **values) -> "Params":
        """A copy with some values replaced, as float64 arrays (validate them with ``make_params``)."""
        unknown = set(values) - set(self._values)
        if unknown:
            raise UsageError(f"Params.replace: unknown parameter(s) {sorted(unknown)}", f"one of: {', '.join(self._values)}")
        return Params({k: (_value(values[k]) if k in values else v) for k, v in self._values.items()}, self._model)

    def as_floats(self) -> dict[str, float]:
        """Plain Python floats (for JSON, files and messages)."""
        return {k: float(v) for k, v in self._values.items()}

    def tree_flatten(self):
        return tuple(self._values.values()), (tuple(self._values), self._model)

    @classmethod
    def tree_unflatten(cls, aux, children):
        keys, model = aux
        return cls(dict(zip(keys, children)), model)


@builds_models  # Walker.model builds this class; mechanics does not import models
@dataclass(frozen=True, eq=False)
class Model:
    """A walker: hybrid system, post-impact section, parameters and catalogued gaits.

    ``gaits`` maps a gait name to its ``GaitEntry``.
    ``check`` is an optional extra validation of the whole parameter set (e.g. a + b = l): it
    raises a ``UsageError`` (reason and hint) for values that break it, as ``Param.check`` does for
    one value; a plain ``ValueError`` is reported by ``make_params`` as a ``UsageError`` too.
    ``parts`` holds the model's own named pieces that analyses written for it read
    (``gaitcycle.models.torso3.parts.ground_reaction``); empty for most models.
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
    parts: Parts = field(default_factory=Parts)
    units: Mapping[str, str] = field(default_factory=dict)
    """The unit of ``"time"`` and of each state coordinate, by name (see ``ModelInfo.unit``):
    what figures write on their axes. Empty: time in s, coordinates in rad."""

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.system.state_names

    @property
    def info(self) -> ModelInfo:
        """The description ``gaitcycle models`` prints: name, title, parameters, catalogued gaits."""
        return ModelInfo.of(self)

    @property
    def walker(self):
        """The ``mechanics.Walker`` this model's impact map comes from (its energies, mass matrix,
        impact), or None for a model whose reset is written directly (``simplest``, ``rimless``)."""
        reset = self.system.domains[-1].reset  # the strike that ends the stride
        return reset.walker if isinstance(reset, Reset) else None

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        known = ", ".join(p.name for p in self.params)
        raise UsageError(f"model {self.name!r} has no parameter {name!r}; its parameters are: {known}", "see `gaitcycle models`")

    def make_params(self, overrides: Mapping[str, float] | None = None, **kw) -> Params:
        """Validated parameters (a frozen ``Params`` pytree): defaults updated by ``overrides`` and keywords.

        A ``Params`` of this model passed back without keywords is returned unchanged: the
        values were validated when it was made, so inner layers pass it on without a check.
        """
        if isinstance(overrides, Params) and overrides.model == self.name and not kw:
            return overrides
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
            try:
                self.check(values)
            except UsageError:
                raise
            except ValueError as e:  # a model's own rule, written as a plain ValueError: a usage error too
                raise UsageError(f"model {self.name!r}: {e}", "the parameters break a rule of the model (its check); "
                                 "see `gaitcycle models`") from None
        return Params({k: np.asarray(v, dtype=np.float64) for k, v in values.items()}, self.name)

    def check_section(self, params: Mapping[str, float] | None = None, *, samples: int = 16, seed: int = 0,
                      scale: float = 0.05, tol: float = 1e-9, raise_on_failure: bool = True) -> "SectionCheck":
        """Check on random states that the section's ``lift`` and ``chart`` agree with the reset Δ.

        Two identities, each on ``samples`` random states near the catalogued gaits' guesses
        (or near x = 0 when there are none), perturbed by ``scale`` (1 + |xᵢ|) per coordinate:

        - chart ∘ lift = id on the section: c(ℓ(z)) = z for z near the guesses' c(x);
        - the reset lands on the lifted section: ℓ(c(Δ(x))) = Δ(x) for x on the guard
          h(x) = 0 (x projected onto it by Newton along ∇h, and onto the section's
          ``constraint`` where it has one). With several domains, the guard and reset are
          the last domain's, whose event ends the stride.

        The error of each is max |a − b| / (1 + max |b|). Returns a ``SectionCheck``; when an
        error exceeds ``tol`` (or a sample is not finite), raises a UsageError naming the
        worst sample, unless ``raise_on_failure=False``.
        """
        import jax
        import numpy as np

        if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 1):
            raise UsageError(f"check_section: samples must be a positive integer, got {samples!r}", "e.g. samples=16")
        if not (isinstance(tol, (int, float)) and 0 < tol < 1) or not (isinstance(scale, (int, float)) and scale > 0):
            raise UsageError(f"check_section: need 0 < tol < 1 and scale > 0, got tol={tol!r}, scale={scale!r}",
                             "e.g. tol=1e-9, scale=0.05")
        p = self.make_params(params)
        n = len(self.state_names)
        bases = [np.asarray(self.guess(g, p), dtype=float) for g in self.gaits] or [np.zeros(n)]
        rng = np.random.default_rng(seed)
        base = np.stack([bases[i % len(bases)] for i in range(samples)])
        x = base + scale * (1.0 + np.abs(base)) * rng.standard_normal(base.shape)
        if len(self.system.domains) > 1:  # guard samples in the last domain's space: where the guesses' strides end
            x = _last_domain_states(self.system, base, p)
            x = x + scale * (1.0 + np.abs(x)) * rng.standard_normal(x.shape)
        last = self.system.domains[-1]
        sec, h, reset = self.section, last.guard.surface, last.jump
        extra = getattr(sec, "constraint", None)

        def residual(y):
            r = jnp.atleast_1d(jnp.asarray(h(y, p), dtype=float))
            return jnp.concatenate([r, jnp.atleast_1d(extra(y, p))]) if extra is not None else r

        def rel(a, b):
            return jnp.max(jnp.abs(a - b)) / (1.0 + jnp.max(jnp.abs(b)))

        def round_trip(z):
            return rel(sec.chart(sec.lift(z, p), p), z)

        def project(x):  # minimum-norm Newton onto h(x) = 0 (and the section's constraint)
            def step(x, _):
                r = residual(x)
                G = jax.jacfwd(residual)(x)
                GG = G @ G.T
                ok = jnp.all(jnp.isfinite(GG)) & (jnp.abs(jnp.linalg.det(GG)) > 0)
                dx = G.T @ jnp.linalg.solve(jnp.where(ok, GG, jnp.eye(GG.shape[0])), r)
                return jnp.where(ok, x - dx, x), None

            x, _ = jax.lax.scan(step, x, None, length=30)
            return x, jnp.max(jnp.abs(residual(x))) <= 1e-10 * (1.0 + jnp.max(jnp.abs(x)))

        def through_reset(x):
            xp = reset(x, p)
            return rel(sec.lift(sec.chart(xp, p), p), xp)

        zb = np.asarray(jax.jit(jax.vmap(lambda y: sec.chart(y, p)))(jnp.asarray(base)))
        z = zb + scale * (1.0 + np.abs(zb)) * rng.standard_normal(zb.shape)  # any section coordinates
        e_chart = np.asarray(jax.jit(jax.vmap(round_trip))(jnp.asarray(z)))
        on_guard, hit = map(np.asarray, jax.jit(jax.vmap(project))(jnp.asarray(x)))
        hit = hit & np.all(np.isfinite(on_guard), axis=1)
        e_reset = np.asarray(jax.jit(jax.vmap(through_reset))(jnp.asarray(on_guard)))
        e_chart = np.where(np.isfinite(e_chart), e_chart, np.inf)  # a non-finite sample is a failure, explicitly
        e_reset = np.where(hit, np.where(np.isfinite(e_reset), e_reset, np.inf), 0.0)
        i, j = int(np.argmax(e_chart)), int(np.argmax(e_reset))
        report = SectionCheck(
            model=self.name, samples=samples, guard_samples=int(np.sum(hit)), tol=float(tol),
            chart_lift_error=float(e_chart[i]), reset_lift_error=float(e_reset[j]) if hit.any() else math.nan,
            worst_chart_state=tuple(float(v) for v in z[i]),
            worst_reset_state=tuple(float(v) for v in on_guard[j]) if hit.any() else (),
        )
        if raise_on_failure and not report.ok:
            raise UsageError(str(report), "the section's lift must return a state on the reset's image and "
                             "chart(lift(z)) = z (see gaitcycle.maps.section)")
        return report

    def guess(self, gait: str, params: dict):
        """Full-state guess for a catalogued gait, as one compiled program where the entry's
        guess traces.

        A catalogued guess is usually the section's lift of a few numbers (for the compass
        gait, the roots of its energy relation): evaluated eagerly it ran a hundred or more
        small programs (267 for the torso biped's), each compiled (or read from the disk
        cache) in every process. Through ``disk_jit`` a warm process neither traces nor
        compiles it. A guess that needs concrete values (one that calls ``float`` on a
        parameter) is evaluated eagerly, where its own errors speak."""
        if gait not in self.gaits:
            known = ", ".join(self.gaits) or "none"
            raise UsageError(f"model {self.name!r} has no catalogued gait {gait!r}; known: {known}", "see `gaitcycle models`")
        fn = self.gaits[gait].guess
        if _GUESS_TRACES.get(fn, True):
            try:
                if keeps_on_disk((fn,), (params,)):
                    (out,) = disk_jit(_guess_kernel, (fn,), (params,))
                else:
                    (out,) = jax.jit(_guess_kernel, static_argnums=0)(fn, params)
            except Exception:  # not traceable (or failing): eager, below
                _GUESS_TRACES[fn] = False
            else:
                _GUESS_TRACES[fn] = True
                return out
        return jnp.asarray(fn(params), dtype=float)


_GUESS_TRACES: dict = {}  # a catalogued guess function -> whether it traces


def _guess_kernel(fn, p):
    return (jnp.asarray(fn(p), dtype=float),)


def _last_domain_states(system, xs, p) -> np.ndarray:
    """The last domain's states before its event on the strides from each row of ``xs``
    (NaN rows where a stride fails: ``check_section`` counts them as off the guard)."""
    from ..hybrid.integrate import Integrator, around

    integ = Integrator()
    run = jax.jit(jax.vmap(lambda x: around(system, x, p, lambda d, y: integ.flow_to_guard(d, y, p)[:3],
                                            lambda d, y: d.jump(y, p))[1]))
    return np.asarray(run(jnp.asarray(xs)))


@dataclass(frozen=True)
class SectionCheck:
    """What ``Model.check_section`` found: the largest relative errors of c∘ℓ = id and of
    ℓ(c(Δ(x))) = Δ(x) over the samples (``guard_samples`` of them reached the guard)."""

    model: str
    samples: int
    guard_samples: int
    tol: float
    chart_lift_error: float
    reset_lift_error: float
    worst_chart_state: tuple = ()  # section coordinates z
    worst_reset_state: tuple = ()

    @property
    def ok(self) -> bool:
        return (self.guard_samples > 0 and self.chart_lift_error <= self.tol
                and self.reset_lift_error <= self.tol)

    def __str__(self) -> str:
        def state(x):
            return "(" + ", ".join(f"{v:+.6g}" for v in x) + ")"

        head = f"section of model {self.model!r}: "
        bad = []
        if not self.chart_lift_error <= self.tol:
            bad.append(f"chart(lift(z)) != z: relative error {self.chart_lift_error:.3g} > {self.tol:g} "
                       f"at z = {state(self.worst_chart_state)}")
        if self.guard_samples == 0:
            bad.append(f"none of the {self.samples} samples could be projected onto the guard, so the reset was not checked")
        elif not self.reset_lift_error <= self.tol:
            bad.append(f"lift(chart(reset(x))) != reset(x): relative error {self.reset_lift_error:.3g} > {self.tol:g} "
                       f"at the guard state x = {state(self.worst_reset_state)}")
        if not bad:
            return (head + f"ok: chart(lift(z)) = z to {self.chart_lift_error:.1e} and lift(chart(reset(x))) = reset(x) "
                    f"to {self.reset_lift_error:.1e} on {self.samples} random states ({self.guard_samples} on the guard)")
        return head + "; ".join(bad)
