"""Gaits: fixed points of the k-stride map, their Floquet multipliers and stability.

    >>> import gaitcycle as gc
    >>> gait = gc.find_gait(gc.models.simplest, gait="long", params={"slope": 0.009})
    >>> print(gait.state[:2], round(gait.period, 6))
    [ 0.2003109 -0.1998325] 3.882464
    >>> gait.stable
    True
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import jax.numpy as jnp
import numpy as np

from ..errors import ComputationError, UsageError
from ..hybrid.integrate import DEFAULT_INTEGRATOR, Integrator, StrideStatus
from ..models import as_model
from ..models.base import Model
from .._kernels import disk_jit, prefetch
from .floquet import order_multipliers
from .natural import march
from .newton import Newton, NewtonStatus, newton_kernel

__all__ = ["Gait", "GaitNotFound", "find_gait", "multipliers"]

MAX_PERIOD = 1000  # a longer period is refused: the k-stride map of one Newton step would take minutes


class GaitNotFound(ComputationError):
    """Newton's method found no gait; ``reason`` says why and ``hint`` what to try (CLI exit 1)."""

    def __init__(self, reason: str, hint: str = "", result: "Gait | None" = None):
        super().__init__(reason, hint)
        self.result = result


@dataclass(frozen=True)
class Gait:
    """A period-k gait. Arrays are numpy (read-only use), times in the model's units.

    ``multipliers``: the m nontrivial Floquet multipliers (eigenvalues of DPᵏ in section
    coordinates), by decreasing modulus. ``trivial_multipliers``: the n − m further
    eigenvalues of the full-state DPᵏ: zero by construction of a post-impact section, one for
    a conserved quantity that the section fixes (a runner's energy). ``domain_times`` (k, J):
    the time each of the k strides spends in each of the system's J domains (one column for a
    one-domain walker, equal to ``step_times``); ``domain_names`` names the columns.
    """

    model: str
    params: dict
    state: np.ndarray
    section_state: np.ndarray
    k: int
    step_times: np.ndarray
    multipliers: np.ndarray
    trivial_multipliers: np.ndarray
    residual: float
    iterations: int
    converged: bool
    reason: str
    jacobian: np.ndarray
    domain_times: np.ndarray | None = None
    domain_names: tuple[str, ...] = ()

    @property
    def period(self) -> float:
        """Time of one period: the sum of the k step times."""
        return float(np.sum(self.step_times))

    @property
    def stable(self) -> bool:
        return bool(self.converged and np.max(np.abs(self.multipliers)) < 1.0)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form used by the CLI (keys fixed by the CLI contract)."""
        pairs = lambda a: [[float(np.real(v)), float(np.imag(v))] for v in a]  # noqa: E731
        return {
            "params": {k: float(v) for k, v in self.params.items()},
            "state": [float(v) for v in self.state],
            "period": self.period,
            "k": self.k,
            "step_times": [float(t) for t in self.step_times],
            **({"domain_times": [dict(zip(self.domain_names, map(float, row))) for row in self.domain_times]}
               if self.domain_times is not None and len(self.domain_names) > 1 else {}),
            "multipliers": pairs(self.multipliers),
            "trivial_multipliers": pairs(self.trivial_multipliers),
            "stable": self.stable,
            "residual": float(self.residual),
            "iterations": int(self.iterations),
        }

    def to_json(self) -> str:
        return json.dumps({"model": self.model, **self.to_dict()})

    def to_series(self, model=None):
        """The gait as one flat ``pandas.Series`` (a row of a tidy table of gaits): ``model``, ``k``,
        ``period``, ``stable``, ``residual``, ``iterations``, the parameters, ``x.<name>`` for the
        state, ``step_time.<j>`` and ``mu<i>.re``/``mu<i>.im``. Names come from ``model`` (the
        Model, or by default the registered model of the gait's name; ``x<i>`` when unknown)."""
        import pandas as pd

        names = None
        try:
            names = as_model(model if model is not None else self.model).state_names
        except ValueError:
            pass
        if names is None or len(names) != len(self.state):
            names = tuple(f"x{i}" for i in range(len(self.state)))
        row: dict[str, Any] = {"model": self.model, "k": self.k, "period": self.period, "stable": self.stable,
                               "converged": bool(self.converged), "residual": float(self.residual),
                               "iterations": int(self.iterations)}
        row.update({f"param.{k}": float(v) for k, v in self.params.items()})
        row.update({f"x.{n}": float(v) for n, v in zip(names, self.state)})
        row.update({f"step_time.{j}": float(t) for j, t in enumerate(self.step_times)})
        for i, mu in enumerate(self.multipliers):
            row[f"mu{i}.re"], row[f"mu{i}.im"] = float(np.real(mu)), float(np.imag(mu))
        return pd.Series(row, name=self.model)


def multipliers(J_z, J_full):
    """(nontrivial, trivial): eig(J_z) by decreasing modulus; the rest of eig(J_full), by increasing modulus."""
    J_z, J_full = np.asarray(J_z), np.asarray(J_full)
    if not (np.all(np.isfinite(J_z)) and np.all(np.isfinite(J_full))):
        n, m = J_full.shape[0], J_z.shape[0]
        return np.full(m, np.nan + 0j), np.full(n - m, np.nan + 0j)
    nontrivial = order_multipliers(np.linalg.eigvals(J_z))
    full = list(np.linalg.eigvals(J_full))
    # the full spectrum is the section's and the trivial ones (0 for the directions the section
    # removes, 1 for a conserved quantity it fixes): take out the nearest match of each
    # nontrivial multiplier, greedily, the rest are the trivial ones
    for mu in nontrivial:
        full.pop(int(np.argmin(np.abs(np.asarray(full) - mu))))
    trivial = np.asarray(full)
    return nontrivial, trivial[np.argsort(np.abs(trivial), kind="stable")]


def _flat_kernel(system, section, k, integ, start, p, limits):
    """The whole gait solve as one compiled program: the start's chart (from a full state
    ``x`` when ``from_state``, else the section state ``z`` as given), the Newton loop, the
    lift of the result and ‖R‖, so that no small eager program runs before or after it.

    R and the end state x are returned though unused: XLA's fusion (and so the last bits of
    a result at the map's noise floor) depends on the outputs, and with them the answers
    are bit-identical to those of the separate programs this kernel replaced."""
    z0 = jnp.where(start["from_state"], section.chart(start["x"], p), start["z"])
    z, ev, it, status, last = newton_kernel(system, section, z0, p, k, integ, limits)
    out = (z, ev.R, ev.J_z, ev.J_full, ev.x, ev.times, ev.status, it, status, last,
           section.lift(z, p), jnp.linalg.norm(ev.R))
    # the domain times only where there are several domains (for one they are the step times,
    # and an output more would change the program, and the last bits, of the one-domain solve)
    return out + (ev.domain_times,) if len(system.domains) > 1 else out


def _solve(system, section, start, p, k, integ, opts):
    """``_flat_kernel`` through the disk cache; ``start`` = {"x", "z", "from_state"} (numpy)."""
    out = disk_jit(_flat_kernel, (system, section, k, integ), (start, p, opts.limits()))
    return tuple(np.asarray(v) for v in out)


def prefetch_solve(model: Model | str, k: int, *, params: Mapping[str, float] | None = None,
                   integrator: Integrator | None = None, newton: Newton | None = None) -> None:
    """Start compiling ``find_gait``'s period-``k`` program for ``model`` on the second core
    (``_kernels.prefetch``), for a caller that solves another gait first: ``gaits`` asks for
    the period-2 program while the period-1 one compiles. Values do not matter, only the
    model, k, the integrator and the Newton options (which are runtime values). Never raises:
    ``find_gait`` itself reports bad arguments."""
    try:
        model = as_model(model, what="prefetch_solve: model")
        start = _start(model, z=np.zeros(len(model.section.names)))
        args = (start, model.make_params(params), (newton or Newton()).limits())
    except Exception:
        return
    prefetch(_flat_kernel, (model.system, model.section, int(k), integrator or DEFAULT_INTEGRATOR), args)


def _start(model, *, x=None, z=None) -> dict:
    """The kernel's start: a full state x (charted in the kernel) or a section state z."""
    n, m = len(model.state_names), len(model.section.names)
    if x is not None:
        return {"x": np.asarray(x, dtype=np.float64), "z": np.zeros(m), "from_state": np.asarray(True)}
    return {"x": np.zeros(n), "z": np.asarray(z, dtype=np.float64), "from_state": np.asarray(False)}


_REASONS = {
    NewtonStatus.FELL_AT_GUESS: (
        "the walker does not complete {k} stride(s) from the guess ({why})",
        "try a guess closer to a gait (see `gaitcycle models`), or check the parameters",
    ),
    NewtonStatus.LINE_SEARCH_FAILED: (
        "Newton's method diverged: no damped step reduced the residual (last trial: {why})",
        "try a better guess, a different --period, or parameters where the gait exists",
    ),
    NewtonStatus.SINGULAR: (
        "the Jacobian DP^k - I is singular (a multiplier is at +1: a fold, or a family of gaits)",
        "move the parameter away from the fold, or use continuation",
    ),
    NewtonStatus.MAX_ITER: (
        "Newton's method did not converge in the iteration limit",
        "try a better guess, or raise the iteration limit (--max-iter; in Python, newton=Newton(max_iter=...))",
    ),
}


def _defect(z, times, nontrivial, trivial, residual) -> str:
    """Why a converged Newton point is no period-k gait (``""`` if it is one): every stride
    must take a positive finite time, and state, residual and multipliers must be finite."""
    if not np.all(np.isfinite(z)):
        return f"the section state {z.tolist()} is not finite"
    if not (np.all(np.isfinite(times)) and np.all(times > 0.0)):
        return f"the step times {times.tolist()} are not all positive and finite"
    if not np.isfinite(residual):
        return "the residual |P^k(z) - z| is not finite"
    if not (np.all(np.isfinite(nontrivial)) and np.all(np.isfinite(trivial))):
        return "its multipliers are not finite"
    return ""


def _newton(model, start: dict, p, k, integ, opts) -> tuple[Gait, str]:
    z, _, J_z, J_full, _, times, _, it, status, last, x, residual, *more = _solve(model.system, model.section, start, p,
                                                                             int(k), integ, opts)
    domain_times = more[0] if more else times[:, None]
    status = NewtonStatus(int(status))
    converged = status == NewtonStatus.CONVERGED
    reason, hint = "converged", ""
    if not converged:
        why = StrideStatus(int(last)).describe()
        if int(last) == StrideStatus.FELL and model.fall_text:
            why = f"{why}: {model.fall_text}"
        template, hint = _REASONS[status]
        reason = template.format(k=int(k), why=why)
    nontrivial, trivial = multipliers(J_z, J_full)
    if converged:  # the result against its own definition, before it is returned
        defect = _defect(z, times, nontrivial, trivial, float(residual))
        if defect:
            converged, reason = False, f"Newton's result is refused: {defect}"
            hint = "try another guess; this point is not a gait of the model"
    gait = Gait(
        model=model.name,
        params={k_: float(v) for k_, v in p.items()},
        state=x,
        section_state=z,
        k=int(k),
        step_times=times,
        multipliers=nontrivial,
        trivial_multipliers=trivial,
        residual=float(residual),
        iterations=int(it),
        converged=bool(converged),
        reason=reason,
        jacobian=J_z,
        domain_times=domain_times,
        domain_names=tuple(d.name for d in model.system.domains),
    )
    return gait, hint


def _catalogue_start(model, name: str, p) -> dict:
    """The kernel's start for the catalogued gait ``name``: its ``section_guess`` where the entry
    has one (host values: no program at all), else ``model.guess(name, p)`` (one compiled
    program where the entry's guess traces: ``Model.guess``)."""
    entry = model.gaits[name]
    if entry.section_guess is not None:
        z = np.asarray(entry.section_guess(p), dtype=np.float64)
        m = len(model.section.names)
        if z.shape != (m,):
            raise UsageError(f"model {model.name!r}: the section guess of gait {name!r} has shape {z.shape}, "
                             f"not ({m},) ({', '.join(model.section.names)})",
                             "GaitEntry.section_guess returns the section coordinates z of the guess")
        return _start(model, z=z)
    return _start(model, x=np.asarray(model.guess(name, p)))


def _path(v0: float, v1: float, n: int) -> np.ndarray:
    if v0 > 0 and v1 > 0 or v0 < 0 and v1 < 0:
        return np.sign(v1) * np.geomspace(abs(v0), abs(v1), n)
    return np.linspace(v0, v1, n)


def _from_seed(model, entry, name, p_target, k, integ, opts, steps=16):
    """Natural continuation (``cycles.natural.march``) of a catalogued gait from its seed
    parameters to p_target, along a geometric (or linear) path of ``steps`` points."""
    names = [n for n in entry.seed if abs(float(entry.seed[n]) - float(p_target[n])) > 0]
    if not names:
        return None
    paths = {n: _path(float(entry.seed[n]), float(p_target[n]), steps) for n in names}

    def params_at(i):
        return {**{a: float(b) for a, b in p_target.items()}, **{n: paths[n][i] for n in names}}

    p0 = model.make_params(params_at(0))
    gait, _ = _newton(model, _catalogue_start(model, name, p0), p0, k, integ, opts)
    if not gait.converged:
        return None

    def solve(z_pred, s_new):  # the corrector at path coordinate s_new, between two path points
        i0 = int(np.floor(s_new))
        frac = s_new - i0
        vals = params_at(i0)
        if frac > 0:
            nxt = params_at(min(i0 + 1, steps - 1))
            vals = {a: (1 - frac) * vals[a] + frac * nxt[a] for a in vals}
        trial, _ = _newton(model, _start(model, z=z_pred), model.make_params(vals), k, integ, opts)
        return (trial, trial.section_state, "") if trial.converged else (None, None, trial.reason)

    end = march(solve, [(0.0, gait.section_state)], steps - 1.0, step=1.0, min_step=1.0 / 32, max_step=2.0)
    return end.result if end.reached else None


def find_gait(
    model: Model,
    guess=None,
    *,
    params: Mapping[str, float] | None = None,
    gait: str | None = None,
    k: int | None = None,
    integrator: Integrator | None = None,
    newton: Newton | None = None,
    throw: bool = True,
) -> Gait:
    """Find a period-k gait of ``model`` (a ``Model`` or its registered name) by damped Newton
    from ``guess`` (a full state).

    Without ``guess``, the catalogued gait ``gait`` (default: the model's first) is
    used; if Newton fails from its guess or lands on another gait, the gait is
    continued from the entry's seed parameters. A given guess is projected onto the
    model's post-impact section. Raises ``GaitNotFound`` (a ``ComputationError``) on
    failure, or with ``throw=False`` returns a Gait with ``converged=False`` and the
    reason. Bad arguments (a guess of the wrong shape or with NaN, unknown parameters or
    gait names, a period outside 1..1000) raise ``UsageError`` (a ``ValueError``).
    """
    model = as_model(model, what="find_gait: model")
    if newton is not None and not isinstance(newton, Newton):
        raise UsageError(f"find_gait: newton must be a Newton(...), got {type(newton).__name__}", "e.g. newton=Newton(tol=1e-10)")
    if gait is not None and not isinstance(gait, str):
        raise UsageError(f"find_gait: gait must be a gait name, got {gait!r}", f"one of: {', '.join(model.gaits) or 'none'}")
    if k is not None and not (isinstance(k, (int, np.integer)) and not isinstance(k, bool) and 1 <= k <= MAX_PERIOD):
        raise UsageError(f"find_gait: period k must be an integer in 1..{MAX_PERIOD}, got {k!r}", "e.g. k=2")
    p = model.make_params(params)
    integ = integrator or DEFAULT_INTEGRATOR
    opts = newton or Newton()
    entry = name = None
    if guess is None:
        name = gait or next(iter(model.gaits), None)
        if name is None:
            raise UsageError(f"model {model.name!r} has no catalogued gait: pass a guess", "find_gait(model, guess, ...)")
        if name not in model.gaits:
            model.guess(name, p)  # its UsageError names the known gaits
        start = _catalogue_start(model, name, p)
        entry = model.gaits[name]
        k = k if k is not None else entry.k
    else:
        if gait is not None:
            raise UsageError("pass either guess= or gait=, not both", "a guess is a state; gait= names a catalogued gait")
        n = len(model.state_names)
        try:
            x_guess = np.asarray(guess)
            if x_guess.dtype == bool or not (np.issubdtype(x_guess.dtype, np.floating) or np.issubdtype(x_guess.dtype, np.integer)):
                raise TypeError
            x_guess = x_guess.astype(float)
        except (TypeError, ValueError):
            raise UsageError(f"guess must be {n} real numbers ({', '.join(model.state_names)}), got {guess!r}",
                             "pass a full state in the model's coordinates") from None
        if x_guess.shape != (n,):
            raise UsageError(
                f"guess must have {n} values ({', '.join(model.state_names)}), got shape {x_guess.shape}",
                "pass a full state in the model's coordinates",
            )
        if not np.all(np.isfinite(x_guess)):
            raise UsageError(f"guess must be finite numbers, got {x_guess.tolist()}", "pass a finite state")
        k = k if k is not None else 1
        start = _start(model, x=x_guess)
    if not (isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k >= 1):
        raise UsageError(f"period k must be an integer ≥ 1, got {k!r}", "e.g. k=2")
    result, hint = _newton(model, start, p, k, integ, opts)
    if entry is not None:
        ok = lambda g: g is not None and g.converged and entry.admits(g)  # noqa: E731
        if not ok(result):
            other = _from_seed(model, entry, name, p, k, integ, opts)
            if ok(other):
                result = other
            elif result.converged:  # Newton found a gait, but not the one asked for
                result = replace(
                    result,
                    converged=False,
                    reason=f"Newton converged to a gait that is not the {name!r} gait (step time {result.step_times[0]:.6g})",
                )
                hint = "pass an explicit guess, or use continuation from a parameter value where the gait exists"
    if not result.converged and throw:
        raise GaitNotFound(result.reason, hint, result)
    return result
