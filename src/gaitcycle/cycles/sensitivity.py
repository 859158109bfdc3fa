"""Exact sensitivities of a gait to the model's parameters, by implicit differentiation.

A period-k gait is a fixed point z* of the k-stride map in section coordinates,
P(z*, p) = z* with P = c ∘ Pᵏ ∘ ℓ (``maps.stride.return_map``). Where I − A is invertible,
A = D_zP(z*, p), the implicit function theorem gives z*(p) near p, with

    dz*/dp = (I − A)⁻¹ D_pP                                       (fixed point)
    dx*/dp = D_zℓ · dz*/dp + D_pℓ                                (post-impact state, x* = ℓ(z*, p))
    dT/dp  = D_zT · dz*/dp + D_pT                                (step times T(z, p) and the period)
    dA/dp  = D_zA[dz*/dp] + D_pA                                 (the Jacobian along the solution)
    dμ     = wᴴ (dA) v / (wᴴ v)                                  (a simple multiplier μ, A v = μ v, wᴴ A = μ wᴴ)
    dρ     = Re(μ̄₀ dμ₀) / |μ₀|                                  (spectral radius ρ = |μ₀|, μ₀ the leading multiplier)
    dg/dp  = g_x dx*/dp + g_T dT/dp + g_p                        (a user function g(x*, T, p))

Every partial derivative comes from forward-mode autodiff through the integrator and the
event time (``hybrid.crossing.event_time``, differentiable to every order): one compiled
pass of ``jacfwd`` over u = (z, θ), θ the chosen parameters, of (P, D_zP, T, ℓ), so the
second derivatives D_uA come with the first at one integration (frozen step sizes: the
derivatives are exact for the discrete map that ``find_gait`` solves).

Where a derivative does not exist it is refused, not returned. Let δ be the relative
accuracy of the stride map and of A (the integrator's ``rtol``: autodiff runs through the
same steps, so A is as accurate as P), and s = max(1, ‖A‖₂) the scale of A's errors.

- **Fold** (I − A singular: a multiplier at +1). The computed dz*/dp has relative error
  about δ s / σ_min(I − A) to first order. When that bound exceeds √δ (fewer than half of
  A's correct digits would be left: ``cond_fold`` = s / σ_min(I − A) > δ^(−1/2), 10⁵ for
  the default rtol 1e-10), nothing that depends on dz*/dp is returned: ``NotDifferentiable``
  is raised, naming the margin. Exactly at a fold σ_min = 0 and the solution z*(p) has a
  square-root end: no derivative exists.
- **Repeated multiplier** (two eigenvalues of A colliding: a double real one, or the
  point where two real multipliers meet and leave as a complex pair). To first order an
  error E of A moves a simple μᵢ by at most rᵢ = κᵢ ‖E‖₂, κᵢ = ‖wᵢ‖ ‖vᵢ‖ / |wᵢᴴ vᵢ| its
  condition number (Wilkinson); with ‖E‖₂ ≤ δ s, μᵢ is refused unless its disc of radius
  rᵢ stays clear of every other multiplier's disc: rᵢ + rⱼ < |μᵢ − μⱼ| for all j ≠ i
  (then the perturbed μᵢ stays alone in its disc, a simple eigenvalue). Near a Jordan block of size two, κᵢ grows like 1/gap, so the refusal starts at a
  gap of order √δ, where A's error can no longer tell the pair from a double root.
- **Spectral radius** ρ = maxᵢ |μᵢ| is differentiable where the maximum is attained by one
  simple real multiplier or one simple complex pair (μ₀, μ̄₀ have one modulus). It is
  refused when μ₀ is refused, when another multiplier's modulus ties with ρ within
  r₀ + rⱼ (two distinct multipliers on the circle of radius ρ: a corner of the maximum),
  or when ρ ≤ r₀ (|μ| has no derivative at μ = 0).

Each refusal of a multiplier or of ρ is a per-quantity reason, its value NaN (``null``
in JSON); a fold raises, as no other quantity survives it.

    >>> import gaitcycle as gc
    >>> g = gc.find_gait(gc.models.simplest, params={"slope": 0.009})
    >>> s = gc.sensitivity(g, wrt=("slope",))
    >>> s.period.shape, s.state.shape, s.multipliers.shape
    ((1,), (1, 4), (1, 2))

The parameters are the model's named parameters (``Model.make_params``). A model with a
constraint among them (the compass gait's a + b = leg_length) is differentiated with the
other names held fixed; the derivative along the constraint (a up, b down) is the
difference of the two columns, d/da − d/db.

``identify`` fits parameters to target gait quantities by least squares (scipy's
``least_squares``), with these derivatives as its exact Jacobian.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import RefusedResult, UsageError
from ..hybrid.integrate import AbstractIntegrator, Integrator, StrideStatus, check_integrator
from ..maps.stride import return_map
from ..models import as_model
from ..models.base import Model
from .._kernels import disk_jit
from .floquet import order_multipliers
from .gait import Gait

__all__ = ["Identification", "NotDifferentiable", "Resolver", "Sensitivity", "Tie", "identify", "sensitivity"]


class NotDifferentiable(RefusedResult):
    """The gait has no derivative with respect to the parameters here (a fold: I − D_zP singular); CLI exit 1."""


@dataclass(frozen=True)
class Sensitivity:
    """Derivatives of a gait with respect to the parameters ``wrt``; the first axis of every array is the name.

    ``section_state`` (q, m) dz*/dp; ``state`` (q, n) dx*/dp of the post-impact state
    (``Gait.state``); ``step_times`` (q, k) and ``period`` (q,); ``multipliers`` (q, m)
    complex, in the order of ``Gait.multipliers``; ``spectral_radius`` (q,);
    ``functions`` {name: (q, ...)} the derivatives of the user functions and
    ``function_values`` their values at the gait. A refused multiplier or spectral
    radius is NaN, with its reason in ``multiplier_reasons`` (one per multiplier, ""
    if none) or ``spectral_radius_reason``. ``cond_fold`` = max(1, ‖A‖₂)/σ_min(I − A)
    and ``multiplier_conditions`` (κᵢ) say how close the refusals were; ``delta`` is
    the accuracy δ they were judged with (see the module docstring).
    """

    model: str
    wrt: tuple[str, ...]
    params: dict
    k: int
    section_state: np.ndarray
    state: np.ndarray
    step_times: np.ndarray
    period: np.ndarray
    multipliers: np.ndarray
    spectral_radius: np.ndarray
    values: np.ndarray  # the gait's multipliers, recomputed from A at the gait (the order of the derivatives)
    multiplier_reasons: tuple[str, ...]
    spectral_radius_reason: str
    cond_fold: float
    multiplier_conditions: np.ndarray
    delta: float
    functions: dict = field(default_factory=dict)
    function_values: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The CLI's JSON form: one entry per name in every list; NaN (refused) stays NaN (strict JSON: null)."""
        pairs = lambda row: [[float(np.real(v)), float(np.imag(v))] for v in row]  # noqa: E731
        out = {
            "wrt": list(self.wrt),
            "params": {a: float(b) for a, b in self.params.items()},
            "k": self.k,
            "state": [[float(v) for v in row] for row in self.state],
            "section_state": [[float(v) for v in row] for row in self.section_state],
            "period": [float(v) for v in self.period],
            "step_times": [[float(v) for v in row] for row in self.step_times],
            "multipliers": [pairs(row) for row in self.multipliers],
            "spectral_radius": [float(v) for v in self.spectral_radius],
            "refused": {
                "multipliers": list(self.multiplier_reasons),
                "spectral_radius": self.spectral_radius_reason,
            },
            "cond_fold": float(self.cond_fold),
        }
        if self.functions:
            out["functions"] = {a: np.asarray(b).tolist() for a, b in self.functions.items()}
        return out


def _kernel(system, section, k, integ, names, z, p):
    """One jacfwd over u = (z, θ) of (A = D_zP, P, T, ℓ) at (z, p): first and second derivatives at once."""
    m = z.shape[0]

    def at(theta):
        return p.replace(**{n: theta[i] for i, n in enumerate(names)})

    def inner(u):
        zz, pp = u[:m], at(u[m:])

        def fz(w):
            zn, _, times, status = return_map(system, section, w, pp, k=k, integrator=integ)
            return zn, (zn, times, status)

        A, (zn, times, status) = jax.jacfwd(fz, has_aux=True)(zz)
        out = (A, zn, times, section.lift(zz, pp))
        return out, (out, status)

    u0 = jnp.concatenate([z, jnp.stack([jnp.asarray(p[n], dtype=float) for n in names])])
    d_out, (out, status) = jax.jacfwd(inner, has_aux=True)(u0)
    A, zn, times, x0 = out
    dA, dzn, dtimes, dx0 = d_out
    return A, zn, times, x0, dA, dzn, dtimes, dx0, status


def _names(model: Model, wrt) -> tuple[str, ...]:
    if isinstance(wrt, str):
        wrt = (wrt,)
    if not isinstance(wrt, Sequence) or not wrt:
        raise UsageError(f"sensitivity: wrt must name at least one parameter, got {wrt!r}",
                         f"e.g. wrt=({model.params[0].name!r},)" if model.params else "")
    names = []
    for n in wrt:
        if not isinstance(n, str):
            raise UsageError(f"sensitivity: parameter names must be strings, got {n!r}", "see `gaitcycle models`")
        model.param(n)  # an unknown name raises a UsageError listing the model's parameters
        if n in names:
            raise UsageError(f"sensitivity: parameter {n!r} is named twice in wrt", "name each parameter once")
        names.append(n)
    return tuple(names)


def _functions(functions) -> dict[str, Callable]:
    if functions is None:
        return {}
    if callable(functions):
        return {getattr(functions, "__name__", "function"): functions}
    if not isinstance(functions, Mapping) or not all(isinstance(a, str) and callable(b) for a, b in functions.items()):
        raise UsageError("sensitivity: functions must be a callable g(state, period, params) or a mapping name -> callable",
                         'e.g. functions={"speed": lambda x, T, p: step_length(x, p) / T}')
    return dict(functions)


def _eig_refusals(A, delta):
    """Eigenvalues of A in ``order_multipliers``' order, right and left eigenvectors, the
    conditions κᵢ, the first-order error radii rᵢ = κᵢ δ max(1, ‖A‖₂) and a reason per eigenvalue."""
    import scipy.linalg

    lam, wl, vr = scipy.linalg.eig(A, left=True, right=True)
    ordered = order_multipliers(lam)
    idx, used = [], set()
    for v in ordered:  # the permutation order_multipliers applied (values are copied exactly)
        j = next(j for j in range(lam.size) if j not in used and lam[j] == v)
        used.add(j)
        idx.append(j)
    lam, wl, vr = lam[idx], wl[:, idx], vr[:, idx]
    scale = max(1.0, float(np.linalg.norm(A, 2))) if A.size else 1.0
    dots = np.einsum("ij,ij->j", wl.conj(), vr)
    norms = np.linalg.norm(wl, axis=0) * np.linalg.norm(vr, axis=0)
    kappa = np.where(np.abs(dots) > 0, norms / np.where(np.abs(dots) > 0, np.abs(dots), 1.0), np.inf)
    r = kappa * delta * scale
    reasons = []
    for i in range(lam.size):
        close = [j for j in range(lam.size) if j != i and not (abs(lam[i] - lam[j]) > r[i] + r[j])]
        if not np.isfinite(kappa[i]):
            reasons.append(f"multiplier {_fmt(lam[i])} is defective (its left and right eigenvectors are orthogonal)")
        elif close:
            reasons.append(f"multiplier {_fmt(lam[i])} is not simple: it is within its error radius {r[i]:.1e} "
                           f"(condition {kappa[i]:.1e}, δ = {delta:.0e}) of {_fmt(lam[close[0]])}")
        else:
            reasons.append("")
    return lam, wl, vr, kappa, r, reasons


def _fmt(v) -> str:
    v = complex(v)
    return f"{v.real:+.6g}{v.imag:+.6g}i" if v.imag != 0 else f"{v.real:+.6g}"


def sensitivity(
    gait: Gait,
    wrt: Sequence[str] | str,
    functions: Mapping[str, Callable] | Callable | None = None,
    *,
    model: Model | None = None,
    integrator: AbstractIntegrator | None = None,
) -> Sensitivity:
    """Derivatives of ``gait`` (fixed point, post-impact state, step times, period, multipliers,
    spectral radius, and ``functions``) with respect to the parameters named in ``wrt``.

    ``gait``: a converged ``Gait`` (``find_gait``), of any period k. ``functions``: a
    mapping name -> g(state, period, params), pure JAX in the post-impact state x*, the
    period T and the model's ``Params``, returning a number or an array. ``model``: the
    gait's model, looked up by ``gait.model`` when not given (pass it for an unregistered
    model). ``integrator``: the one the gait was found with (default ``Integrator()``).

    Raises ``UsageError`` for an unknown or repeated name, a gait that did not converge or
    a model that is not the gait's; ``NotDifferentiable`` at a fold (see the module
    docstring for the thresholds). A repeated multiplier, or a tie for the spectral radius,
    is a per-quantity refusal (NaN with a reason), not an exception.
    """
    if not isinstance(gait, Gait):
        raise UsageError(f"sensitivity: gait must be a Gait (from find_gait), got {type(gait).__name__}",
                         "find one with gc.find_gait(model, ...)")
    if model is None:
        from ..models import get_model

        try:
            model = get_model(gait.model)
        except ValueError:
            raise UsageError(f"sensitivity: the gait's model {gait.model!r} is not registered", "pass model=") from None
    if isinstance(model, str):
        model = as_model(model, what="sensitivity: model")
    if not isinstance(model, Model) or model.name != gait.model:
        raise UsageError(f"sensitivity: model must be the gait's Model ({gait.model!r}), got {model!r}",
                         "pass the model the gait was found on")
    if not gait.converged:
        raise UsageError(f"sensitivity: the gait did not converge ({gait.reason})", "pass a converged gait")
    names = _names(model, wrt)
    fns = _functions(functions)
    integ = check_integrator(integrator, "sensitivity") if integrator is not None else Integrator()
    delta = float(getattr(integ, "rtol", 1e-10))
    p = model.make_params(gait.params)
    z = jnp.asarray(gait.section_state, dtype=float)
    m, k = z.shape[0], gait.k

    A, zn, times, x0, dA, dzn, dtimes, dx0, status = map(
        np.asarray, disk_jit(_kernel, (model.system, model.section, k, integ, names), (z, p)))
    if int(status) != StrideStatus.STRIKE or not (np.all(np.isfinite(A)) and np.all(np.isfinite(dA))
                                                  and np.all(np.isfinite(dzn)) and np.all(np.isfinite(dtimes))):
        raise RefusedResult(f"sensitivity: the {k} stride(s) from the gait's state did not all end in a strike "
                            f"({StrideStatus(int(status)).describe()})", "check that the gait and the integrator match")
    q = len(names)
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    M = np.eye(m) - A
    smin = float(np.linalg.svd(M, compute_uv=False)[-1])
    cond_fold = scale / smin if smin > 0 else math.inf
    if not (cond_fold <= delta ** -0.5):
        raise NotDifferentiable(
            f"the gait is at (or within the accuracy of) a fold: I - D_zP is singular to working accuracy "
            f"(sigma_min = {smin:.2e}, max(1, |A|) / sigma_min = {cond_fold:.2e} > delta^(-1/2) = {delta ** -0.5:.0e}), "
            "so the gait has no derivative with respect to the parameters here",
            "move the parameters away from the fold, or follow the branch round it with continuation",
        )
    B = dzn[:, m:]
    dz = np.linalg.solve(M, B)  # (m, q)
    D = np.vstack([dz, np.eye(q)])  # the tangent directions in u = (z, θ)
    d_times = dtimes @ D  # (k, q)
    d_x = dx0 @ D  # (n, q)
    d_A = np.einsum("abu,uq->qab", dA, D)  # (q, m, m)

    lam, wl, vr, kappa, r, reasons = _eig_refusals(A, delta)
    dmu = np.full((q, m), complex(np.nan, np.nan))  # refused: NaN in both parts (JSON [null, null])
    for i in range(m):
        if reasons[i]:
            continue
        w, v = wl[:, i], vr[:, i]
        dmu[:, i] = np.einsum("a,qab,b->q", w.conj(), d_A, v) / (w.conj() @ v)
    rho_reason = ""
    drho = np.full(q, np.nan)
    if m:
        mu0 = lam[0]
        partner = [j for j in range(1, m) if mu0.imag != 0 and abs(lam[j] - np.conj(mu0)) <= r[0] + r[j]]
        ties = [j for j in range(1, m) if j not in partner and abs(abs(mu0) - abs(lam[j])) <= r[0] + r[j]]
        if reasons[0]:
            rho_reason = f"the leading multiplier is refused: {reasons[0]}"
        elif abs(mu0) <= r[0]:
            rho_reason = f"the spectral radius {abs(mu0):.2e} is within its error radius of 0, where |mu| has no derivative"
        elif ties:
            rho_reason = (f"the spectral radius is attained by two distinct multipliers, {_fmt(mu0)} and {_fmt(lam[ties[0]])} "
                          f"(moduli within {r[0] + r[ties[0]]:.1e}): a corner of max |mu|, no derivative")
        else:
            drho = np.real(np.conj(mu0) * dmu[:, 0]) / abs(mu0)
    dfun, fvals = {}, {}
    if fns:
        T = float(np.sum(times))
        dT = np.sum(d_times, axis=0)
        for name, g in fns.items():
            dfun[name], fvals[name] = _function_derivative(g, name, p, names, x0, T, d_x, dT)
    return Sensitivity(
        model=model.name,
        wrt=names,
        params=p.as_floats(),
        k=k,
        section_state=dz.T.copy(),
        state=d_x.T.copy(),
        step_times=d_times.T.copy(),
        period=np.sum(d_times, axis=0),
        multipliers=dmu,
        spectral_radius=drho,
        values=lam,
        multiplier_reasons=tuple(reasons),
        spectral_radius_reason=rho_reason,
        cond_fold=cond_fold,
        multiplier_conditions=kappa,
        delta=delta,
        functions=dfun,
        function_values=fvals,
    )


def _function_derivative(g, name, p, names, x0, T, d_x, dT):
    """dg/dθⱼ = jvp of g at (x*, T, p) along (dx*/dθⱼ, dT/dθⱼ, e_j): one forward pass per name."""
    zero = jax.tree.map(jnp.zeros_like, p)
    x0, T = jnp.asarray(x0), jnp.asarray(T)
    try:
        value = g(x0, T, p)
        rows = []
        for j, n in enumerate(names):
            dp = zero.replace(**{n: 1.0})
            _, t = jax.jvp(g, (x0, T, p), (jnp.asarray(d_x[:, j]), jnp.asarray(dT[j]), dp))
            rows.append(np.asarray(t, dtype=float))
    except (TypeError, KeyError, ValueError) as e:
        raise UsageError(f"sensitivity: function {name!r} failed on (state, period, params): {type(e).__name__}: {e}",
                         "a function takes (state, period, params) and returns a number or an array, in JAX") from None
    return np.stack(rows), np.asarray(value, dtype=float)


# ---------------------------------------------------------------------------- re-solving along a design path

_TERM = re.compile(r"\s*([+-]?)\s*(?:(\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)\s*(\*)?\s*)?([A-Za-z_]\w*)?\s*")


@dataclass(frozen=True)
class Tie:
    """A parameter that follows others by a linear rule, t = c + Σⱼ aⱼ pⱼ (``"leg_length - a"``).

    Holding a model's constraint while its parameters vary: the compass gait's a + b =
    leg_length is kept with ``Tie.parse("b", "leg_length - a", model)``. The derivative of
    any gait quantity f along a varied parameter pᵢ is then the chain rule
    df/dpᵢ = ∂f/∂pᵢ + Σ_t (∂f/∂t) aₜᵢ, every partial from ``sensitivity``.
    """

    name: str
    constant: float
    coefficients: tuple[tuple[str, float], ...]

    @classmethod
    def parse(cls, name: str, text: str, model: Model) -> "Tie":
        """Parse ``text``: terms c, NAME or c*NAME joined by + and − (no products of names)."""
        if not isinstance(text, str) or not text.strip():
            raise UsageError(f"tie {name}: expected a linear expression of parameters, got {text!r}", 'e.g. "leg_length - a"')
        pos, const, coef = 0, 0.0, {}
        text_ = text.strip()
        while pos < len(text_):
            m_ = _TERM.match(text_, pos)
            sign, number, star, ident = m_.groups() if m_ else (None,) * 4
            if m_ is None or m_.end() == pos or (number is None and ident is None) or (star and ident is None) \
                    or (pos > 0 and not sign) or (number is not None and ident is not None and not star):
                raise UsageError(f"tie {name}: cannot read {text!r} at {text_[pos:]!r}",
                                 'a linear expression: terms c, NAME or c*NAME joined by + and -, e.g. "leg_length - a"')
            c = (-1.0 if sign == "-" else 1.0) * (float(number) if number is not None else 1.0)
            if ident is None:
                const += c
            else:
                model.param(ident)  # an unknown name raises a UsageError listing the parameters
                if ident == name:
                    raise UsageError(f"tie {name}: the rule refers to {name} itself", 'e.g. "leg_length - a"')
                coef[ident] = coef.get(ident, 0.0) + c
            pos = m_.end()
        model.param(name)
        return cls(name, const, tuple(coef.items()))

    def value(self, values: Mapping[str, float]) -> float:
        return self.constant + sum(a * float(values[n]) for n, a in self.coefficients)


def _ties(model: Model, tied, names, who) -> tuple[Tie, ...]:
    if tied is None:
        return ()
    if not isinstance(tied, Mapping):
        raise UsageError(f"{who}: tied must be a mapping name -> linear rule, got {tied!r}", 'e.g. tied={"b": "leg_length - a"}')
    out = tuple(t if isinstance(t, Tie) else Tie.parse(n, t, model) for n, t in tied.items())
    for t in out:
        if t.name in names:
            raise UsageError(f"{who}: {t.name} is both varied and tied", "vary it, or tie it to the varied ones, not both")
        other = [n for n, _ in t.coefficients if n in {u.name for u in out}]
        if other:
            raise UsageError(f"{who}: tie {t.name} refers to the tied parameter {other[0]}", "write each rule in untied parameters")
    return out


class Resolver:
    """The gait along a path of parameter values x (the varied ``names``), each gait Newton's
    solution warm-started from the previous one (its state and period k), with its
    sensitivity. ``measure(gait, sensitivity, C)`` turns them into what the caller fits or
    optimises; C (q_all × q) maps derivatives with respect to (names, tied names) to
    derivatives with respect to the varied names (the identity on the names, the rules'
    coefficients on the tied ones: the chain rule of ``Tie``). Results are cached by x, so
    an optimiser asking for the value and the gradient at one point solves one gait.

    Each gait starts from the nearest one solved so far, moved by its exact tangent
    (x*(p) + dx*/dp Δp). ``path`` lists the varied parameters of every gait solved, in
    order; ``gait`` is the last one. A gait that is lost (Newton fails: a fall, no strike, no convergence) raises
    ``GaitNotFound``, a fold ``NotDifferentiable``; both carry ``at`` (the parameters of the
    iterate: names and tied) for the caller to report.
    """

    def __init__(self, model: Model, who: str, names, p0, gait0: Gait, measure, *, tied=None, functions=None,
                 integrator=None):
        self.model, self.who, self.names, self.p0 = model, who, tuple(names), p0
        self.ties = _ties(model, tied, self.names, who)
        self.wrt = self.names + tuple(t.name for t in self.ties)
        self.C = np.zeros((len(self.wrt), len(self.names)))
        self.C[: len(self.names)] = np.eye(len(self.names))
        for i, t in enumerate(self.ties):
            for n, a in t.coefficients:
                if n in self.names:
                    self.C[len(self.names) + i, self.names.index(n)] = a
        self.measure, self.fns, self.integrator = measure, _functions(functions), integrator
        self.gait, self.path, self._cache, self._solved = gait0, [], {}, []

    def values(self, x) -> dict:
        """All parameters at x: the start's, the varied ones set to x, the tied ones by their rules."""
        values = {**self.p0.as_floats(), **{n: float(v) for n, v in zip(self.names, x)}}
        for t in self.ties:
            values[t.name] = t.value(values)
        return values

    def __call__(self, x):
        from .gait import GaitNotFound, find_gait

        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._cache:
            values = self.values(x)
            at = {n: values[n] for n in self.wrt}
            try:
                p = self.model.make_params(values)
            except ValueError as e:  # a UsageError, or a model check's ValueError (e.g. a + b = leg_length)
                raise UsageError(f"{self.who}: an iterate broke the model's parameter rules ({getattr(e, 'reason', e)})",
                                 "vary the parameters that the rule ties together (e.g. a and b with leg_length), "
                                 'or tie one to the others (tied={"b": "leg_length - a"})') from None
            # start from the nearest gait solved so far (an optimiser's trial step may jump far and come back:
            # starting from the last gait can then land on another branch), moved to x by its tangent dx*/dp
            last, starts = self.gait, [self.gait.state]
            if self._solved:
                xs = np.array([x_ for x_, _, _ in self._solved])
                span = np.maximum(np.abs(xs).max(axis=0), 1e-12)
                j = int(np.argmin(np.sum(((xs - np.asarray(x, dtype=float)) / span) ** 2, axis=1)))
                xj, last, sj = self._solved[j]
                dp = np.zeros(len(self.wrt))
                dp[: len(self.names)] = np.asarray(x, dtype=float) - xj
                dp[len(self.names):] = [values[t.name] - last.params[t.name] for t in self.ties]
                starts = [last.state + sj.state.T @ dp, last.state, self.gait.state]  # the tangent can overshoot
            for start in starts:
                h = find_gait(self.model, start, params=p, k=last.k, integrator=self.integrator, throw=False)
                if h.converged:
                    break
            if not h.converged:
                e = GaitNotFound(f"{self.who}: the gait was lost at {_at(at)}: {h.reason}",
                                 "narrow the parameters varied, or start closer", h)
                e.at = at
                raise e
            try:
                s = sensitivity(h, wrt=self.wrt, functions=self.fns, model=self.model, integrator=self.integrator)
            except NotDifferentiable as e:
                e.at = at
                raise
            self.path.append({n: values[n] for n in self.names})
            try:
                out = self.measure(h, s, self.C)
            except Exception:
                self.path.pop()  # not a good iterate: the path and the warm start stay at the last good one
                raise
            self.gait = h
            self._solved.append((np.asarray(x, dtype=float).copy(), h, s))
            self._cache[key] = (h, s, out)
        return self._cache[key]


def _at(values: Mapping[str, float]) -> str:
    return ", ".join(f"{n}={v:.10g}" for n, v in values.items())


# ---------------------------------------------------------------------------- identification

_BUILT_IN = ("period", "step_time", "spectral_radius")


@dataclass(frozen=True)
class Identification:
    """What ``identify`` found: the fitted ``params`` (all of them; ``fitted`` the varied
    ones), the gait there, each target's ``values`` beside ``targets``, the relative
    ``residuals`` (value − target)/scale, the least-squares ``cost`` (½ Σ residual²),
    scipy's ``status`` and ``message``, the evaluation counts, and ``path``: the
    parameters of every iterate at which the gait was solved, in order."""

    model: str
    params: dict
    fitted: dict
    gait: Gait | None
    targets: dict
    values: dict
    residuals: dict
    cost: float
    status: int
    message: str
    nfev: int
    njev: int
    path: tuple

    @property
    def success(self) -> bool:
        return self.status > 0

    def to_dict(self) -> dict[str, Any]:
        return {"model": self.model, "params": dict(self.params), "fitted": dict(self.fitted), "targets": dict(self.targets),
                "values": dict(self.values), "residuals": dict(self.residuals), "cost": self.cost, "status": self.status,
                "message": self.message, "nfev": self.nfev, "njev": self.njev, "path": [dict(p) for p in self.path],
                "gait": None if self.gait is None else self.gait.to_dict()}


def _quantities(model: Model, names, fns) -> None:
    known = (*_BUILT_IN, *model.state_names, *fns)
    for n in names:
        if n not in known:
            raise UsageError(f"identify: unknown target {n!r}", f"one of: {', '.join(known)} (or pass functions={{{n!r}: g}})")


def _quantity(name, model, gait, s):
    """(value, d value / d wrt) of a target quantity at ``gait``, from its sensitivity ``s``."""
    if name == "period":
        return gait.period, s.period
    if name == "step_time":  # the mean step time of the period
        return gait.period / gait.k, s.period / gait.k
    if name == "spectral_radius":
        if s.spectral_radius_reason:
            raise NotDifferentiable(f"identify: the spectral radius has no derivative at {gait.params}: "
                                    f"{s.spectral_radius_reason}", "fit other quantities, or start elsewhere")
        return float(np.max(np.abs(gait.multipliers))), s.spectral_radius
    if name in s.functions:
        v = np.asarray(s.function_values[name], dtype=float)
        if v.shape != ():
            raise UsageError(f"identify: function {name!r} must return a number, got shape {v.shape}", "return a scalar")
        return float(v), s.functions[name].reshape(-1)
    i = model.state_names.index(name)
    return float(gait.state[i]), s.state[:, i]


def identify(
    model: Model,
    targets: Mapping[str, float],
    vary: Sequence[str],
    *,
    params: Mapping[str, float] | None = None,
    guess=None,
    gait: str | None = None,
    k: int | None = None,
    functions: Mapping[str, Callable] | None = None,
    tied: Mapping[str, str] | None = None,
    integrator: AbstractIntegrator | None = None,
    tol: float = 1e-10,
    max_nfev: int = 100,
    progress: Callable[[dict, dict], None] | None = None,
    reduced: Callable[[Mapping], Mapping[str, Any]] | None = None,
) -> Identification:
    """Parameters ``vary`` that make a gait's quantities meet ``targets``, by least squares
    with exact Jacobians (scipy.optimize.least_squares, trust-region reflective, within the
    parameters' valid ranges).

    Minimises ½ Σᵢ ((yᵢ(p) − yᵢ*) / sᵢ)², sᵢ = |yᵢ*| (1 where the target is 0), over the
    varied parameters. Each yᵢ is a gait quantity: ``period``, ``step_time`` (period / k),
    ``spectral_radius``, a post-impact state coordinate by name (e.g. ``q1``), or a key of
    ``functions`` (g(state, period, params) -> number, in JAX); its Jacobian row is the
    gait's exact sensitivity (``sensitivity``). The gait is first found as by ``find_gait``
    (``params``, ``guess``, ``gait``, ``k``), then re-solved at each iterate from the last one.

    ``reduced(params) -> {name: number}`` (in JAX) fits quantities of a reduced model
    instead, quantities of the parameters alone: no gait of the full model is solved, the
    targets are keys of ``reduced``'s result, and the Jacobian is ``jax.jacfwd`` of it
    (e.g. the step time and fixed point of torso3's 1-D map (37), ``theory.torso3``).
    ``gait`` in the result is then None.

    Raises ``UsageError`` for an unknown target or parameter; ``ComputationError`` when
    the gait is lost at an iterate (it names the parameters there), ``NotDifferentiable``
    at a fold. A fit that stops short (iteration limit) is returned with ``status`` 0.
    ``progress(params, values)`` is called after each gait solved (the varied parameters
    and the target quantities there).

        >>> import gaitcycle as gc
        >>> target = gc.find_gait(gc.models.simplest, params={"slope": 0.012}).period
        >>> fit = gc.identify(gc.models.simplest, {"period": target}, ["slope"], params={"slope": 0.009})
        >>> round(fit.fitted["slope"], 8), fit.success
        (0.012, True)
    """
    from scipy.optimize import least_squares

    from ..errors import ComputationError
    from .gait import GaitNotFound, find_gait

    model = as_model(model, what="identify: model")
    if not isinstance(targets, Mapping) or not targets:
        raise UsageError(f"identify: targets must be a non-empty mapping name -> value, got {targets!r}",
                         'e.g. targets={"period": 1.2}')
    fns = _functions(functions)
    if reduced is None:
        _quantities(model, list(targets), fns)
    elif not callable(reduced) or functions is not None or guess is not None or gait is not None or k is not None:
        raise UsageError("identify: reduced must be a callable params -> {name: value}, without functions, guess, gait or k",
                         "reduced quantities need no gait: pass only targets, vary, params, tied")
    goal = {}
    for n, v in targets.items():
        try:
            goal[n] = float(v)
        except (TypeError, ValueError):
            raise UsageError(f"identify: target {n} must be a number, got {v!r}", f"e.g. {n}=1.0") from None
        if not math.isfinite(goal[n]):
            raise UsageError(f"identify: target {n} must be finite, got {v!r}", f"e.g. {n}=1.0")
    names = _names(model, list(vary) if not isinstance(vary, str) else vary)
    p0 = model.make_params(params)
    scale = np.array([abs(v) if v != 0 else 1.0 for v in goal.values()])
    y_goal = np.array(list(goal.values()))
    low = np.array([model.param(n).low for n in names], dtype=float)
    high = np.array([model.param(n).high for n in names], dtype=float)
    x0 = np.array([float(p0[n]) for n in names])
    fit = functools.partial(least_squares, x0=x0, bounds=(low, high), method="trf", x_scale="jac", xtol=tol, ftol=tol,
                            gtol=tol, max_nfev=max_nfev)
    if reduced is not None:
        return _identify_reduced(model, reduced, goal, names, p0, tied, fit, progress, y_goal, scale)
    g = find_gait(model, guess, params=p0, gait=gait, k=k, integrator=integrator)

    def measure(h, s, C):
        rows = [_quantity(n, model, h, s) for n in goal]
        y = np.array([v for v, _ in rows])
        J = np.stack([np.asarray(d, dtype=float) for _, d in rows]) @ C
        if progress is not None:
            progress(resolver.path[-1], {n: float(v) for n, v in zip(goal, y)})
        return (y - y_goal) / scale, J / scale[:, None], y

    resolver = Resolver(model, "identify", names, p0, g, measure, tied=tied, functions=fns, integrator=integrator)

    def solve(x):
        try:
            return resolver(x)[2]
        except GaitNotFound as e:
            raise ComputationError(e.reason, "start closer to the targets, or narrow the parameters varied") from None

    res = fit(lambda x: solve(x)[0], jac=lambda x: solve(x)[1])
    h, _, (r, _, y) = resolver(res.x)  # solved (and cached) when least_squares evaluated it
    return _identification(model, dict(h.params), names, h, goal, res, r, y, resolver.path)


def _identification(model, params, names, gait, goal, res, r, y, path) -> Identification:
    return Identification(
        model=model.name,
        params=params,
        fitted={n: float(v) for n, v in zip(names, res.x)},
        gait=gait,
        targets=dict(goal),
        values={n: float(v) for n, v in zip(goal, y)},
        residuals={n: float(v) for n, v in zip(goal, r)},
        cost=float(0.5 * np.sum(r * r)),
        status=int(res.status),
        message=str(res.message),
        nfev=int(res.nfev),
        njev=int(res.njev or 0),
        path=tuple(path),
    )


def _identify_reduced(model, reduced, goal, names, p0, tied, fit, progress, y_goal, scale) -> Identification:
    """``identify`` on quantities of the parameters alone: least squares on ``reduced(params)``
    with its Jacobian by jacfwd in the varied parameters (the tied ones follow their rules)."""
    from ..errors import ComputationError

    ties = _ties(model, tied, names, "identify")
    base = {k: jnp.asarray(v, dtype=float) for k, v in p0.items()}

    def at(x):
        values = {**base, **{n: x[i] for i, n in enumerate(names)}}
        for t in ties:
            values[t.name] = t.constant + sum(a * values[n] for n, a in t.coefficients)
        return values

    def measured(x):
        q = reduced(at(x))
        missing = [n for n in goal if n not in q]
        if missing:
            raise UsageError(f"identify: reduced gives no {', '.join(map(repr, missing))}",
                             f"it gives: {', '.join(q)}")
        return jnp.stack([jnp.asarray(q[n], dtype=float).reshape(()) for n in goal])

    kernel = jax.jit(lambda x: (measured(x), jax.jacfwd(measured)(x)))
    cache, path = {}, []

    def solve(x):
        key = np.asarray(x, dtype=float).tobytes()
        if key not in cache:
            y, J = (np.asarray(a, dtype=float) for a in kernel(jnp.asarray(x, dtype=float)))
            if not (np.all(np.isfinite(y)) and np.all(np.isfinite(J))):
                raise ComputationError(f"identify: the reduced quantities are not finite at "
                                       f"{dict(zip(names, map(float, x)))}", "start closer to the targets")
            path.append({n: float(v) for n, v in zip(names, x)})
            if progress is not None:
                progress(path[-1], {n: float(v) for n, v in zip(goal, y)})
            cache[key] = ((y - y_goal) / scale, J / scale[:, None], y)
        return cache[key]

    res = fit(lambda x: solve(x)[0], jac=lambda x: solve(x)[1])
    r, _, y = solve(res.x)
    params = {k: float(v) for k, v in at(jnp.asarray(res.x, dtype=float)).items()}
    return _identification(model, params, names, None, goal, res, r, y, path)
