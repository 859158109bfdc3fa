"""Design by gradients: the parameters that minimise (or maximise) a property of a gait.

``optimize(model, objective, vary={name: (low, high)})`` minimises J(p) = f(x*(p), T(p), p)
over the varied parameters within their bounds, where x*(p) is the gait's post-impact
state and T(p) its period. The gait is re-solved at each iterate, warm-started from the
last one (``sensitivity.Resolver``, shared with ``identify``), and the gradient is exact:
dJ/dp = f_x dx*/dp + f_T dT/dp + f_p (``sensitivity``). The optimiser is scipy's
``minimize`` with bounds (L-BFGS-B by default, or trust-constr); none is written here.

Objectives (each a function of one gait):

- ``"spectral-radius"``: ρ = maxᵢ |μᵢ| of the nontrivial multipliers, dρ from the leading
  multiplier (refused where ρ is attained by two distinct multipliers: a corner).
- ``"step-time"``: the mean step time T/k.
- ``"speed"``: step length / step time, v = d/T for a period-1 gait. The step length d is
  the distance between the feet at heel strike, read from the model's geometry at the
  post-impact state: |r_swing_foot| with the stance foot at the origin (``Model.geometry``;
  for the compass gait d = 2 l sin(q1 + ψ) = 2 l sin((q1 − q2)/2), the legs symmetric
  about the slope normal). Use ``maximize=True`` for the fastest gait.
- ``"cost"``: the mechanical cost of transport, the positive work per weight and distance,
  c = W / (M g d). A passive walker's only energy source is gravity: over one step the
  centre of mass drops d sin γ, so W = M g d sin γ and c = sin γ, whatever the design. It is
  offered for the passive walkers on a slope (``simplest``, ``compass``, ``rimless``), where
  only the slope changes it; other models need a user function.
- a callable f(state, period, params) -> number in JAX.

The run stops with a status, not an exception, when the gait is lost:

- ``"converged"``: scipy reports success, or it stopped early (L-BFGS-B's line search finding
  no decrease) at a point that is first-order optimal: the exact projected gradient in the
  unit box of the bounds is at most ``KKT_TOL``·(1 + |f|). Each value comes from a re-solved
  gait, so it carries Newton's noise, ε ≈ 1e-9 in the objective (a residual tolerance of 1e-10
  times the objective's sensitivity to the state). A line search along a gradient g can gain at
  most about |g|²/(2H), H the curvature (of order 1 in the unit box), so below
  ``KKT_TOL`` = √ε ≈ 3e-5 the decrease it looks for is lost in that noise; the gradient
  itself is exact;
  ``"stopped"``: the iteration limit or another stop without success (scipy's message says which);
- ``"fold"``: an iterate is at (or within the accuracy of) a fold, where the gait has no
  derivative (``NotDifferentiable``);
- ``"corner"``: the spectral radius has no derivative at an iterate (two multipliers tie
  for the largest modulus, or the leading one is repeated), a corner of max |μ| that a
  gradient method cannot pass;
- ``"lost"``: no gait at an iterate (the walker fell, no strike, Newton failed: ``GaitNotFound``).

``lost_at`` then gives the parameters of that iterate (for all three) and the result's optimum, gait and
value are those of the last good iterate (``last_good``).

    >>> import gaitcycle as gc
    >>> target = gc.find_gait(gc.models.simplest, params={"slope": 0.0105}).period
    >>> r = gc.optimize(gc.models.simplest, lambda x, T, p: (T - target) ** 2, {"slope": (0.005, 0.012)},
    ...                 params={"slope": 0.009})
    >>> r.status, round(r.optimum["slope"], 6)
    ('converged', 0.0105)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from ..errors import UsageError
from ..models import as_model
from ..models.base import Model
from .gait import Gait, GaitNotFound, find_gait
from .sensitivity import NotDifferentiable, Resolver, _at, _names

KKT_TOL = 3e-5  # first-order optimality accepted when scipy stops early (see the module docstring)

__all__ = ["OBJECTIVES", "Optimization", "optimize"]

OBJECTIVES = ("spectral-radius", "step-time", "speed", "cost")
_PASSIVE_ON_SLOPE = ("simplest", "compass", "rimless")  # gravity is their only energy source


@dataclass(frozen=True)
class Optimization:
    """What ``optimize`` found: ``optimum`` (the varied parameters), ``params`` (all of them),
    the ``gait`` there and the objective's ``value`` and exact ``gradient``; ``status`` and
    ``message`` (see the module docstring); ``path``: the accepted iterates in order, each
    the varied parameters with the objective ``value``, starting at the start; ``nfev`` gaits
    solved; where the gait was lost, ``lost_at`` (the parameters there) and ``last_good``."""

    model: str
    objective: str
    maximize: bool
    optimum: dict
    params: dict
    gait: Gait
    value: float
    gradient: dict
    status: str
    message: str
    nit: int
    nfev: int
    path: tuple
    lost_at: dict | None = None
    last_good: dict | None = None

    @property
    def success(self) -> bool:
        return self.status == "converged"

    def to_dict(self) -> dict[str, Any]:
        return {"model": self.model, "objective": self.objective, "maximize": self.maximize, "status": self.status,
                "message": self.message, "optimum": dict(self.optimum), "value": self.value, "gradient": dict(self.gradient),
                "params": dict(self.params), "nit": self.nit, "nfev": self.nfev, "path": [dict(p) for p in self.path],
                "lost_at": self.lost_at, "last_good": self.last_good, "gait": self.gait.to_dict()}


def _step_length(model: Model):
    if model.geometry is None:
        raise UsageError(f"optimize: model {model.name!r} has no geometry, so its step length is unknown",
                         "pass the speed as a function f(state, period, params)")

    def d(x, p):
        foot = model.geometry(x, p)["swing_foot"][0]  # the trailing foot at 0+, the stance foot at the origin
        return jnp.sqrt(foot[0] ** 2 + foot[1] ** 2)

    return d


def _objective(model: Model, objective, k: int) -> tuple[str, Callable | None]:
    """(name, f(state, period, params)); f is None for the spectral radius (read from the multipliers)."""
    if callable(objective):
        return getattr(objective, "__name__", "objective"), objective
    if objective == "spectral-radius":
        return objective, None
    if objective == "step-time":
        return objective, lambda x, T, p: T / k
    if objective == "speed":
        if k != 1:
            raise UsageError(f"optimize: speed is defined here for a period-1 gait, got k = {k}",
                             "pass f(state, period, params) for a longer period")
        d = _step_length(model)
        return objective, lambda x, T, p: d(x, p) / T
    if objective == "cost":
        if model.name not in _PASSIVE_ON_SLOPE:
            raise UsageError(f"optimize: the cost of transport of {model.name!r} is not built in (it is sin(slope) only "
                             "for the passive walkers on a slope: " + ", ".join(_PASSIVE_ON_SLOPE) + ")",
                             "pass it as a function f(state, period, params)")
        return objective, lambda x, T, p: jnp.sin(p["slope"])
    raise UsageError(f"optimize: unknown objective {objective!r}",
                     f"one of: {', '.join(OBJECTIVES)}, or a function f(state, period, params)")


def _bounds(model: Model, vary) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    if not isinstance(vary, Mapping) or not vary:
        raise UsageError(f"optimize: vary must be a non-empty mapping name -> (low, high), got {vary!r}",
                         'e.g. vary={"hip_mass": (2.0, 20.0)}')
    names = _names(model, list(vary))
    low, high = [], []
    for n in names:
        b = vary[n]
        try:
            lo, hi = (float(v) for v in b)
        except (TypeError, ValueError):
            raise UsageError(f"optimize: the bounds of {n} must be two numbers (low, high), got {b!r}", f"e.g. {n}=(0.1, 1.0)") from None
        par = model.param(n)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise UsageError(f"optimize: the bounds of {n} must be finite with low < high, got ({lo:g}, {hi:g})", f"e.g. {n}=(0.1, 1.0)")
        if lo < par.low or hi > par.high:
            raise UsageError(f"optimize: the bounds of {n}, ({lo:g}, {hi:g}), leave its valid range [{par.low:g}, {par.high:g}]",
                             "narrow the bounds")
        low.append(lo)
        high.append(hi)
    return names, np.array(low), np.array(high)


def optimize(
    model: Model,
    objective: str | Callable,
    vary: Mapping[str, tuple[float, float]],
    *,
    params: Mapping[str, float] | None = None,
    guess=None,
    gait: str | None = None,
    k: int | None = None,
    tied: Mapping[str, str] | None = None,
    maximize: bool = False,
    method: str = "L-BFGS-B",
    integrator=None,
    tol: float = 1e-9,
    max_iter: int = 100,
    progress: Callable[[dict, float], None] | None = None,
) -> Optimization:
    """Minimise (``maximize=True``: maximise) ``objective`` of a gait over the parameters
    ``vary`` = {name: (low, high)}, from the gait found as by ``find_gait`` (``params``,
    ``guess``, ``gait``, ``k``), which must lie within the bounds.

    ``tied``: parameters that follow the varied ones by a linear rule (``sensitivity.Tie``),
    e.g. ``{"b": "leg_length - a"}`` to vary the compass gait's a with a + b = leg_length.
    ``method``: ``"L-BFGS-B"`` or ``"trust-constr"``; ``tol`` its gradient and function
    tolerance, ``max_iter`` its iteration limit. ``progress(params, value)`` is called after
    each gait solved.

    Raises ``UsageError`` for a bad objective, name, bound or start, and ``GaitNotFound``
    when there is no gait at the start. A gait lost on the way is a status of the result.
    """
    from scipy.optimize import minimize

    model = as_model(model, what="optimize: model")
    if method not in ("L-BFGS-B", "trust-constr"):
        raise UsageError(f"optimize: method must be 'L-BFGS-B' or 'trust-constr', got {method!r}", "e.g. method='L-BFGS-B'")
    if not (isinstance(max_iter, int) and not isinstance(max_iter, bool) and max_iter >= 1):
        raise UsageError(f"optimize: max_iter must be an integer >= 1, got {max_iter!r}", "e.g. max_iter=100")
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise UsageError(f"optimize: tol must be a number in (0, 1), got {tol!r}", "e.g. tol=1e-9")
    names, low, high = _bounds(model, vary)
    p0 = model.make_params(params)
    x0 = np.array([float(p0[n]) for n in names])
    outside = [n for n, v, lo, hi in zip(names, x0, low, high) if not lo <= v <= hi]
    if outside:
        n = outside[0]
        raise UsageError(f"optimize: the start {n}={float(p0[n]):g} is outside its bounds {tuple(vary[n])}",
                         f"set {n} inside the bounds (params=/--set), or widen them")
    g0 = find_gait(model, guess, params=p0, gait=gait, k=k, integrator=integrator)
    name, f = _objective(model, objective, g0.k)
    sign = -1.0 if maximize else 1.0

    def measure(h, s, C):
        if f is None:
            if s.spectral_radius_reason:
                e = NotDifferentiable(f"optimize: the spectral radius has no derivative at {_at(resolver.path[-1])}: "
                                      f"{s.spectral_radius_reason}", "")
                e.at, e.corner = dict(resolver.path[-1]), True
                raise e
            value, grad = float(np.max(np.abs(h.multipliers))), s.spectral_radius
        else:
            v = np.asarray(s.function_values["objective"], dtype=float)
            if v.shape != ():
                raise UsageError(f"optimize: the objective must return a number, got shape {v.shape}", "return a scalar")
            value, grad = float(v), s.functions["objective"].reshape(-1)
        grad = np.asarray(grad, dtype=float) @ C
        if progress is not None:
            progress(resolver.path[-1], value)
        return value, grad

    fns = {"objective": f} if f is not None else None
    resolver = Resolver(model, "optimize", names, p0, g0, measure, tied=tied, functions=fns, integrator=integrator)
    h0, _, (v0, _) = resolver(x0)
    path = [{**resolver.path[-1], "value": v0}]

    # scipy works in the unit box u = (x − low)/(high − low): parameters of different units and ranges
    # (a hip mass in kg, a length in m) get one scale, so one tolerance means the same for each
    width = high - low
    to_x = lambda u: np.clip(low + width * np.asarray(u, dtype=float), low, high)  # noqa: E731

    def fun(u):
        _, _, (v, d) = resolver(to_x(u))
        return sign * v, sign * d * width

    def record(*args):
        xk = to_x(getattr(args[0], "x", args[0]))  # trust-constr passes (x, state); L-BFGS-B x (or an OptimizeResult)
        _, _, (v, _) = resolver(xk)
        path.append({**{n: float(a) for n, a in zip(names, xk)}, "value": v})

    lost_at = last_good = None
    status = message = None
    nit = 0
    try:
        u0 = (x0 - low) / width
        if method == "L-BFGS-B":
            res = minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(names), callback=record,
                           options={"maxiter": max_iter, "ftol": tol, "gtol": tol})
        else:
            from scipy.optimize import Bounds

            res = minimize(fun, u0, jac=True, method="trust-constr", bounds=Bounds(0.0, 1.0), callback=record,
                           options={"maxiter": max_iter, "gtol": tol, "xtol": tol})
        x_best = to_x(res.x)
        status = "converged" if res.success else "stopped"
        message, nit = str(res.message), int(getattr(res, "nit", 0))
        if not res.success and nit < max_iter:
            # scipy gave up (L-BFGS-B's line search, typically) where each value carries the
            # re-solved gait's noise: accept the point if it is first-order optimal there
            u = np.asarray(res.x, dtype=float)
            _, g = fun(u)
            g = np.where(((u <= 0.0) & (g > 0)) | ((u >= 1.0) & (g < 0)), 0.0, g)  # the projected gradient
            bound = KKT_TOL * (1.0 + abs(float(res.fun)))
            if float(np.max(np.abs(g))) <= bound:
                status = "converged"
                message = (f"{message} (scipy); first-order optimal: the projected gradient in the unit box of the "
                           f"bounds is {float(np.max(np.abs(g))):.2e} <= {bound:.1e}")
    except (GaitNotFound, NotDifferentiable) as e:
        status = "lost" if isinstance(e, GaitNotFound) else "corner" if getattr(e, "corner", False) else "fold"
        lost_at = dict(getattr(e, "at", {}))
        last_good = {n: float(resolver.gait.params[n]) for n in resolver.wrt}
        message = e.reason
        x_best = np.array([resolver.gait.params[n] for n in names])
        nit = len(path) - 1
    h, _, (value, grad) = resolver(x_best)
    return Optimization(
        model=model.name,
        objective=name,
        maximize=bool(maximize),
        optimum={n: float(v) for n, v in zip(names, x_best)},
        params=dict(h.params),
        gait=h,
        value=float(value),
        gradient={n: float(v) for n, v in zip(names, grad)},
        status=status,
        message=message,
        nit=nit,
        nfev=len(resolver.path),
        path=tuple(path),
        lost_at=lost_at,
        last_good=last_good,
    )
