"""The reduced gait search of Proposition 1 (Freidovich et al.): grid scan of (28), Newton in (a, b),
natural continuation in a parameter, confirmation by the full stride map, and cross-validation
against full shooting. The equations themselves are in ``theory.vhc.reduced``.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..._kernels import Deferred, disk_jit, prefetch
from ...errors import ComputationError, RefusedResult
from ...hybrid.integrate import Integrator
from ...cycles.floquet import section_jacobian
from ...cycles.natural import march, secant_predict
from ...cycles.solve import NewtonStatus, damped_newton
from ...models.base import Model
from .reduced import VHCProblem, _configurations, _integrate, coefficients, case2_slope, constraint_ode, energy_roots, reset_relations

__all__ = [
    "CONFIRM",
    "Cycle",
    "REDUCED",
    "SCAN",
    "confirm",
    "cross_validate",
    "energy_root_index",
    "follow",
    "newton",
    "profile",
    "scan",
    "search",
    "stability_boundary",
]

REDUCED = Integrator(rtol=1e-12, atol=1e-13, max_steps=2048)  # (26) has no events: a fixed θ interval
CONFIRM = Integrator(rtol=1e-12, atol=1e-13, max_steps=8192)  # the full stride map, to check a cycle
SPAN_MIN = 1e-6  # |c − a| below this (rad) is the legs-together root of (28), not a step
STRIDE_TOL = 1e-8  # a confirmed cycle: |P(x) − x| and |T_full − T| within this, relative to 1 + |x|, 1 + T


_SCAN_TOLERANCES = {"rtol": 1e-6, "atol": 1e-8, "t_max": 20.0}  # SCAN's leaves, in Integrator's field order


@functools.cache
def _scan_integrator() -> Integrator:
    """``SCAN``: diffrax's Tsit5 at rough tolerances, to seed Newton."""
    import diffrax

    return Integrator(solver=diffrax.Tsit5(), max_steps=256, **_SCAN_TOLERANCES)


# scan()'s default, built where its kernel is traced: a warm process does not import diffrax for
# Tsit5 (the leaves are SCAN's rtol, atol and t_max, runtime values as an explicit SCAN's are)
_SCAN = Deferred("gaitcycle.theory.vhc.search.SCAN", _scan_integrator, tuple(_SCAN_TOLERANCES.values()))


def __getattr__(name):  # SCAN, the public name, built on first use
    if name == "SCAN":
        return _scan_integrator()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _evaluate(prob, integ, u, r, p):
    def fn(u):
        R, yT, bd, _ = _integrate(prob, u[0], u[1], r, p, integ)
        return R, (R, yT[2], bd[0], bd[3])

    J, (R, T, d, f) = jax.jacfwd(fn, has_aux=True)(u)
    return R, J, T, d, f


def _newton_kernel(prob, integ, u0, r, p, tol, max_iter):
    """Damped Newton (``cycles.solve.damped_newton``) on the residuals of (28) in u = (a, b):
    the Armijo factor 1 − λ/4, |R| ≤ tol absolute, at most ``max_iter`` evaluations, the
    guess included. Returns (u, |R|, evaluations, converged, T, d, f, e, c − a) at the last
    accepted point, e = q2(0+) and c − a the step's θ span (``_configurations``)."""

    def fn(u):
        R, J, T, d, f = _evaluate(prob, integ, u, r, p)
        return R, J, jnp.asarray(True), (T, d, f)

    sol = damped_newton(fn, u0, tol=tol, max_iter=max_iter, max_evals=max_iter, relative=False)
    T, d, f = sol.aux
    q_plus, q_minus = _configurations(prob, sol.u[0], p)
    return (sol.u, sol.residual, sol.evaluations, sol.status == NewtonStatus.CONVERGED, T, d, f, q_plus[1],
            q_minus[0] - q_plus[0])


def _scan_kernel(prob, integ, A, B, p):
    g = lambda a, b, r: jnp.linalg.norm(_integrate(prob, a, b, r, p, integ)[0])  # noqa: E731
    return (jax.vmap(lambda a, b: jnp.stack([g(a, b, 0), g(a, b, 1)]))(A, B),)


def _profile_kernel(prob, integ, n, u, r, p):
    R, yT, bd, sol = _integrate(prob, u[0], u[1], r, p, integ, dense=n)
    d, q_plus, q_minus, f, h, E0 = bd
    s = sol.ts[:-1]
    th = q_plus[0] + s * (q_minus[0] - q_plus[0])
    ys = sol.ys[:-1]
    dd, K, D = jax.vmap(lambda t, y: constraint_ode(prob, t, y[0], y[1], E0, p))(th, ys)
    al, be, _ = jax.vmap(lambda t, y, z: coefficients(prob, t, y[0], y[1], z, p))(th, ys, dd)
    scale = jnp.linalg.norm(al, axis=1) * jnp.linalg.norm(be, axis=1)
    f2 = jax.vmap(lambda t, y: case2_slope(prob, t, y[0], p))(th, ys)
    return th, ys, dd, K, D, D / scale, f2


# -- results ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cycle:
    """A period-1 gait found by the reduced search (Proposition 1).

    ``state``: post-impact (q1, q2, q1_dot, q2_dot) = (a, e, b, f); ``period``: the step
    time T (e); ``d_root``: which root of (22) (0: larger |d|), ``d``: its value;
    ``residual_28``: |R| of (28); ``case``: 1, or 2 if D ≡ 0 on a sub-arc (27) was met,
    with ``min_abs_D`` (relative to |α||β|) and ``D_sign_changes`` along the arc;
    ``seconds``: wall time of the compiled Newton solve.
    ``multipliers``, ``stride_residual``, ``stable``: from the full stride map at ``state``
    (``confirm``), NaN until confirmed.
    """

    params: dict
    state: np.ndarray
    period: float
    d_root: int
    d: float
    residual_28: float
    iterations: int
    case: int = 1
    min_abs_D: float = math.nan
    D_sign_changes: int = 0
    multipliers: np.ndarray = field(default_factory=lambda: np.full(3, np.nan + 0j))
    trivial_multipliers: np.ndarray = field(default_factory=lambda: np.full(1, np.nan + 0j))
    stride_residual: float = math.nan
    stride_period: float = math.nan
    seconds: float = math.nan  #: wall time of the compiled Newton solve (not the Case check or the stride map)
    theta_span: float = math.nan  #: c − a, the stance angle swept in one step (0: legs together, no step)

    def defect(self) -> str:
        """Why this cycle fails its own definition, or ``""`` if it passes every check.

        A cycle of (28) must be a step: finite state, θ sweeping a nonzero angle c − a
        (a = c is the legs-together root, where (28) holds trivially), a positive finite
        step time T (e), and |R| of (28) at Newton's tolerance. Once confirmed, the full
        stride map must strike (status 0), return to the state (|P(x) − x| ≤ 1e-8·(1 + |x|)),
        in the same time (to 1e-8·(1 + T)), with finite multipliers.
        """
        x = np.asarray(self.state, dtype=float)
        if not np.all(np.isfinite(x)):
            return f"the state {x.tolist()} is not finite"
        if not (np.isfinite(self.theta_span) and abs(self.theta_span) > SPAN_MIN):
            return (f"degenerate step: theta sweeps {self.theta_span:.3g} rad from impact to impact (legs together at "
                    f"q1 = {x[0]:.6g}); (28) holds trivially there")
        if not (np.isfinite(self.period) and self.period > 0.0):
            return f"the step time T = {self.period:.6g} is not positive"
        if not (np.isfinite(self.residual_28) and self.residual_28 <= 1e-9):
            return f"|R| of (28) = {self.residual_28:.3g} is above 1e-9"
        if math.isnan(self.stride_residual):
            return ""  # not confirmed yet
        scale = 1.0 + float(np.max(np.abs(x)))
        if not (np.isfinite(self.stride_residual) and self.stride_residual <= STRIDE_TOL * scale):
            return (f"the full stride map does not return to the state: |P(x) - x| = {self.stride_residual:.3g} "
                    f"(allowed {STRIDE_TOL * scale:.1e}; inf: no strike)")
        if not abs(self.stride_period - self.period) <= STRIDE_TOL * (1.0 + self.period):
            return f"the full stride takes {self.stride_period:.10g}, the reduced cycle {self.period:.10g}"
        if not (np.all(np.isfinite(self.multipliers)) and np.all(np.isfinite(self.trivial_multipliers))):
            return "its multipliers are not finite"
        return ""

    @property
    def stable(self) -> bool:
        return bool(np.all(np.isfinite(self.multipliers)) and np.max(np.abs(self.multipliers)) < 1.0)

    @property
    def u(self) -> np.ndarray:
        return np.array([self.state[0], self.state[2]])

    def to_dict(self) -> dict[str, Any]:
        pairs = lambda a: [[float(np.real(v)), float(np.imag(v))] for v in a]  # noqa: E731
        return {
            "state": [float(v) for v in self.state],
            "period": float(self.period),
            "stable": self.stable,
            "multipliers": pairs(self.multipliers),
            "trivial_multipliers": pairs(self.trivial_multipliers),
            "d_root": int(self.d_root),
            "d": float(self.d),
            "residual_28": float(self.residual_28),
            "stride_residual": float(self.stride_residual),
            "stride_period": float(self.stride_period),
            "case": int(self.case),
            "min_abs_D": float(self.min_abs_D),
            "D_sign_changes": int(self.D_sign_changes),
            "iterations": int(self.iterations),
            "theta_span": float(self.theta_span),
        }


def _params(model: Model, params) -> dict:
    if isinstance(params, dict) and all(isinstance(v, jax.Array) for v in params.values()) and set(params) == {
        q.name for q in model.params
    }:
        return params
    return model.make_params(params)


def newton(model: Model, guess, d_root: int, *, params: Mapping | None = None, integrator: Integrator = REDUCED,
           tol: float = 1e-12, max_iter: int = 40, throw: bool = False) -> Cycle | None:
    """Solve (28) = 0 for (a, b) on root ``d_root`` of (22) from ``guess`` = (a, b).

    A converged solution is kept only if it passes ``Cycle.defect`` (a real step, T > 0).
    Otherwise: ``None``, or with ``throw=True`` a ``ComputationError`` (no convergence)
    or ``RefusedResult`` (converged to something that is not a cycle), with the reason.
    """
    prob = VHCProblem.of(model)
    if d_root not in (0, 1):
        raise ValueError(f"d_root must be 0 (larger |d|) or 1, got {d_root!r}")
    g = np.asarray(guess, dtype=float)
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise ValueError(f"guess must be two finite numbers (a, b) = (q1(0+), q1_dot(0+)), got {guess!r}")
    p = _params(model, params)
    t0 = time.perf_counter()
    u, rn, it, done, T, d, f, e, span = disk_jit(*_newton_call(prob, integrator, g, d_root, p, tol, max_iter))
    seconds = time.perf_counter() - t0 if bool(done) else math.nan
    if not bool(done):
        if throw:
            raise ComputationError(
                f"Newton on (28) from (a, b) = ({g[0]:.6g}, {g[1]:.6g}) did not converge on root {d_root} of (22) "
                f"(|R| = {float(rn):.3g} after {int(it)} iterations)", "start closer to a cycle")
        return None
    u = np.asarray(u)
    state = np.array([u[0], float(e), u[1], float(f)])
    span = float(span)
    c = Cycle(params={k: float(v) for k, v in p.items()}, state=state, period=float(T), d_root=int(d_root),
              d=float(d), residual_28=float(rn), iterations=int(it), seconds=seconds, theta_span=span)
    why = c.defect()
    if why:
        if throw:
            raise RefusedResult(f"Newton on (28) from (a, b) = ({g[0]:.6g}, {g[1]:.6g}) reached no cycle: {why}",
                                "start closer to a cycle")
        return None
    th, ys, dd, K, D, rel, f2 = _profile(prob, integrator, u, int(d_root), p)
    small = np.abs(rel) < 1e-9
    case = 2 if np.any(small[:-1] & small[1:]) else 1  # D ≡ 0 on a sub-arc: two neighbouring samples
    return replace(c, case=case, min_abs_D=float(np.min(np.abs(rel))),
                   D_sign_changes=int(np.sum(np.sign(D[1:]) != np.sign(D[:-1]))))


def _newton_call(prob, integ, g, d_root, p, tol, max_iter):
    # numpy arguments: ``jnp.asarray`` of a host array runs an XLA program of its own (one per
    # shape and dtype, read from the persistent cache in a warm process: milliseconds each)
    return _newton_kernel, (prob, integ), (np.asarray(g, dtype=float), np.asarray(d_root, dtype=np.int32), p,
                                           np.asarray(float(tol)), np.asarray(int(max_iter), dtype=np.int32))


def _profile_call(prob, integ, u, r, p, n=201):
    return _profile_kernel, (prob, integ, int(n)), (np.asarray(u, dtype=float), np.asarray(r, dtype=np.int32), p)


def _confirm_call(model, state, p, integrator=None):
    return _stride_kernel, (model.system, model.section, integrator or CONFIRM), (np.asarray(state, dtype=float), p)


def _profile(prob, integ, u, r, p, n=201):
    return [np.asarray(v) for v in disk_jit(*_profile_call(prob, integ, u, r, p, n))]


def profile(model: Model, cycle: Cycle, n: int = 201) -> dict:
    """The constraint φ_*(θ) of a cycle on n points of [a, c]: θ, φ, φ', φ'', θ̇², D, f₂ (27)."""
    prob = VHCProblem.of(model)
    p = _params(model, cycle.params)
    th, ys, dd, K, D, rel, f2 = _profile(prob, REDUCED, cycle.u, cycle.d_root, p, n)
    return {"theta": np.asarray(th), "phi": np.asarray(ys[:, 0]), "dphi": np.asarray(ys[:, 1]),
            "time": np.asarray(ys[:, 2]), "ddphi": np.asarray(dd), "theta_dot_sq": np.asarray(K),
            "D": np.asarray(D), "D_relative": rel, "case2_slope": np.asarray(f2)}


def scan(model: Model, params=None, *, a_range=(0.02, 0.6), b_range=(-3.0, -0.2), n=(32, 32),
         integrator: Integrator | None = None):
    """|R| of (28) on an (a, b) grid for both roots of (22): ``(a, b, values[na, nb, 2])``.

    ``integrator``: None is ``SCAN`` (Tsit5 at rtol 1e-6: rough values to seed Newton)."""
    prob = VHCProblem.of(model)
    p = _params(model, params)
    a = np.linspace(*a_range, n[0])
    b = np.linspace(*b_range, n[1])
    A, B = np.meshgrid(a, b, indexing="ij")
    (v,) = disk_jit(_scan_kernel, (prob, _SCAN if integrator is None else integrator), (np.asarray(A.ravel(), dtype=float), np.asarray(B.ravel(), dtype=float), p))
    return a, b, np.asarray(v).reshape(n[0], n[1], 2)


def _local_minima(v):
    """Grid indices of local minima (8 neighbours) of a 2-D array, judged on finite values only.

    A cell is a minimum when it is finite and no finite neighbour inside the grid is
    smaller; non-finite cells (where (22) has no real root or the walker stalls) are
    masked out explicitly, never compared, so the result does not depend on how NaN
    compares or propagates. A cell beside the masked region is a seed like any other:
    the unstable compass cycle lies next to it. Such seeds can lead Newton to roots of
    (28) that are no steps (legs together); ``newton`` refuses those (``Cycle.defect``).
    """
    v = np.asarray(v, dtype=float)
    finite = np.isfinite(v)
    w = np.where(finite, v, 0.0)
    n0, n1 = v.shape
    is_min = finite.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if not (di or dj):
                continue
            # cells (si, sj) have their neighbour (i + di, j + dj) inside the grid, at (ti, tj)
            si, ti = slice(max(0, -di), n0 - max(0, di)), slice(max(0, di), n0 - max(0, -di))
            sj, tj = slice(max(0, -dj), n1 - max(0, dj)), slice(max(0, dj), n1 - max(0, -dj))
            smaller = np.zeros_like(finite)
            smaller[si, sj] = finite[ti, tj] & (w[ti, tj] < w[si, sj])
            is_min &= ~smaller
    return np.argwhere(is_min)


def search(model: Model, params=None, *, a_range=(0.02, 0.6), b_range=(-3.0, -0.2), n=(32, 32),
           integrator: Integrator = REDUCED, confirm_cycles: bool = True, max_seeds: int = 6,
           refused: list | None = None) -> list[Cycle]:
    """Every period-1 cycle the reduced search finds: scan (a, b) for each root of (22), then Newton.

    The grid's local minima of |R| (28) (``_local_minima``: finite cells whose neighbours
    are all finite) seed Newton, smallest |R| first; distinct converged (a, b) are kept.
    Each is checked against its own definition (``Cycle.defect``) and, unless
    ``confirm_cycles=False``, against the full stride map (``confirm``); a candidate that
    fails is dropped, and appended to ``refused`` as ``{"seed", "d_root", "reason"}`` when
    a list is given. Sorted by root, then a.
    """
    prob = VHCProblem.of(model)
    p = _params(model, params)
    # the kernels after the scan, built on the second core while the scan's kernel compiles
    u0, x0 = np.zeros(2), np.zeros(len(model.state_names))
    prefetch(*_newton_call(prob, integrator, u0, 0, p, 1e-12, 40))
    prefetch(*_profile_call(prob, integrator, u0, 0, p))
    if confirm_cycles:
        prefetch(*_confirm_call(model, x0, p))
    a, b, v = scan(model, p, a_range=a_range, b_range=b_range, n=n)
    found: list[Cycle] = []
    for r in (0, 1):
        idx = _local_minima(v[:, :, r])
        vals = v[idx[:, 0], idx[:, 1], r]
        idx = idx[np.lexsort((idx[:, 1], idx[:, 0], vals))][:max_seeds]  # by |R|, ties by grid index
        for i, j in idx:
            seed = (float(a[i]), float(b[j]))
            try:
                c = newton(model, seed, r, params=p, integrator=integrator, throw=True)
            except ComputationError as e:
                if refused is not None and isinstance(e, RefusedResult):
                    refused.append({"seed": list(seed), "d_root": r, "reason": e.reason})
                continue
            if any(o.d_root == r and np.max(np.abs(o.u - c.u)) < 1e-7 for o in found):
                continue
            if confirm_cycles:
                c = confirm(model, c)
                why = c.defect()
                if why:
                    if refused is not None:
                        refused.append({"seed": list(seed), "d_root": r, "reason": why})
                    continue
            found.append(c)
    found.sort(key=lambda c: (c.d_root, c.state[0]))
    return found


# -- the full stride map at a reduced cycle ------------------------------------------------------


def _stride_kernel(system, section, integ, x, p):
    from ...maps.stride import stride

    def one(x):
        s = stride(system, x, p, integrator=integ)
        return s.x_plus, (s.x_plus, s.time, s.status)

    J, (x_next, t, status) = jax.jacfwd(one, has_aux=True)(x)
    return x_next, J, section_jacobian(section, section.chart(x, p), x_next, J, p), t, status


def confirm(model: Model, cycle: Cycle, integrator: Integrator | None = None) -> Cycle:
    """The cycle with the full stride map's residual |P(x) − x|, step time and multipliers at its state."""
    from ...cycles.gait import multipliers

    p = _params(model, cycle.params)
    x_next, J, Jz, t, status = disk_jit(*_confirm_call(model, cycle.state, p, integrator))
    nontrivial, trivial = multipliers(np.asarray(Jz), np.asarray(J))
    res = float(np.linalg.norm(np.asarray(x_next) - cycle.state)) if int(status) == 0 else math.inf
    return replace(cycle, multipliers=nontrivial, trivial_multipliers=trivial, stride_residual=res,
                   stride_period=float(t))


def _march(model, hist, s, r, base, param, integrator, min_fraction=1.0 / 64, throw=False):
    """Newton in (a, b) at ``param = s`` by natural continuation (``cycles.natural.march``) from
    the last solved value in ``hist`` (a list of (value, u)) with the secant predictor; a step
    that fails is halved (Newton cannot start where (22) has no real root), one that succeeds doubles. Appends each solved value
    to ``hist``; returns (Cycle at s or None, seconds of all solves). With ``throw=True`` a
    lost family raises ``ComputationError`` naming the last value solved, the value that
    failed and Newton's reason."""

    secs = 0.0

    def solve(u_pred, v):
        nonlocal secs
        t0 = time.perf_counter()
        try:
            c, why = newton(model, u_pred, r, params=model.make_params({**base, param: float(v)}),
                            integrator=integrator, throw=True), ""
        except ComputationError as e:
            c, why = None, e.reason
        secs += time.perf_counter() - t0
        return c, None if c is None else c.u, why

    full = s - hist[-1][0]
    end = march(solve, hist, s, step=full, min_step=abs(full) * min_fraction)
    if not end.reached:
        if throw:
            raise ComputationError(
                f"the reduced family (root {r} of (22)) was lost on the way from {param} = {end.last:.8g} "
                f"to {s:.8g}: no solution at {param} = {float(end.failed_at):.8g} with the step cut to "
                f"{abs(full) * min_fraction:.3g}; last reason: {end.why}",
                "march in smaller steps, or start from a cycle closer to this value")
        return None, secs
    return end.result, secs


def follow(model: Model, cycle: Cycle, slopes, *, param: str = "slope", integrator: Integrator = REDUCED):
    """The reduced family of ``cycle`` over ``slopes``, in the order given (natural continuation: secant
    predictor, Newton in (a, b), the step halved where Newton fails).

    Returns ``(cycles, seconds)``: one Cycle (or None) per value and the wall time of each solve.
    """
    out, secs = [], []
    hist = [(float(cycle.params[param]), cycle.u)]
    base = dict(cycle.params)
    for s in slopes:
        c, t = _march(model, hist, float(s), cycle.d_root, base, param, integrator)
        out.append(c)
        secs.append(t)
    return out, secs


def energy_root_index(model: Model, state, params=None) -> int:
    """Which root of (22) (0: larger |d|, 1) a period-1 gait's post-impact state lies on; −1 if neither."""
    prob = VHCProblem.of(model)
    p = _params(model, params)
    x = np.asarray(state, dtype=float)
    roots = energy_roots(prob, jnp.asarray(x[0]), jnp.asarray(x[2]), p)
    fs = [float(reset_relations(prob, jnp.asarray(x[0]), jnp.asarray(x[2]), d, p)[2]) for d in roots]
    err = np.abs(np.asarray(fs) - x[3])
    return int(np.argmin(err)) if np.min(err) < 1e-6 * (1.0 + abs(x[3])) else -1


def stability_boundary(model: Model, cycle: Cycle, lo: float, hi: float, *, param: str = "slope",
                       tol: float = 1e-6) -> float:
    """The value of ``param`` in [lo, hi] where the reduced family of ``cycle`` loses stability:
    max |μ| = 1, μ from the full stride map (``confirm``) at the reduced cycle; bisection."""
    base = dict(cycle.params)
    hist = [(float(cycle.params[param]), cycle.u)]

    def excess(v):
        c, _ = _march(model, hist, float(v), cycle.d_root, base, param, REDUCED, throw=True)
        c = confirm(model, c)
        why = c.defect()
        if why:
            raise RefusedResult(f"the reduced cycle at {param} = {v:.8g} fails the full stride map: {why}",
                                "the reduced family has left the model's gaits here")
        return float(np.max(np.abs(c.multipliers))) - 1.0

    f_lo, f_hi = excess(lo), excess(hi)
    if np.sign(f_lo) == np.sign(f_hi):
        raise ComputationError(f"max |multiplier| - 1 has the same sign at {param} = {lo:g} and {hi:g}",
                               "widen the bracket [lo, hi] around the loss of stability")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        f_mid = excess(mid)
        lo, f_lo, hi, f_hi = (mid, f_mid, hi, f_hi) if np.sign(f_mid) == np.sign(f_lo) else (lo, f_lo, mid, f_mid)
    return 0.5 * (lo + hi)



def _outward(values, start):
    """Indices of ``values`` ordered outward from ``start``: below it descending, then above ascending."""
    v = np.asarray(values, dtype=float)
    below = [i for i in np.argsort(-v) if v[i] <= start]
    above = [i for i in np.argsort(v) if v[i] > start]
    return [below, above]


def cross_validate(model: Model, slopes, *, start_slope: float = math.radians(2.87), families=(0, 1)) -> dict:
    """Both reduced families against full shooting (``find_gait``) on the same slopes, timed side by side.

    From the reduced cycles at ``start_slope`` (found by ``search``), each family is
    followed over ``slopes`` by Newton in (a, b) (reduced) and by Newton on the stride map
    (full), both with the same secant predictor in the slope, outward from the start.
    Returns ``{"rows": [...], "cost": {...}}``; a row holds the slope, family, both states
    and periods and their differences; times exclude compilation (warm-up solves first).
    """
    from ...cycles.gait import find_gait

    slopes = np.asarray(slopes, dtype=float)
    base = {k: float(v) for k, v in model.make_params().items()}
    p0 = model.make_params({**base, "slope": start_slope})
    t0 = time.perf_counter()
    cycles = {c.d_root: c for c in search(model, p0, confirm_cycles=False)}
    t_search = time.perf_counter() - t0
    rows, t_red, t_full, t_kernel, n_full_fail = [], [], [], [], 0
    for r in families:
        if r not in cycles:
            raise ComputationError(f"the reduced search found no cycle on root {r} of (22) at slope {start_slope:g}",
                                   "choose start_slope where `gaitcycle vhc` finds both families")
        start = cycles[r]
        # warm-up: compile the full-shooting kernel at the start point
        full0 = find_gait(model, start.state, params={**base, "slope": start_slope})
        for idx in _outward(slopes, start_slope):
            hist_r = [(start_slope, start.u)]
            hist_f = [(start_slope, full0.state)]
            for i in idx:
                s = float(slopes[i])

                c, secs = _march(model, hist_r, s, r, base, "slope", REDUCED)
                t_red.append(secs)
                t = time.perf_counter()
                g = find_gait(model, secant_predict(hist_f, s), params={**base, "slope": s}, throw=False)
                t_full.append(time.perf_counter() - t)
                if c is None or not g.converged:
                    n_full_fail += int(not g.converged)
                    rows.append({"slope": s, "d_root": r, "reduced": None if c is None else c.state.tolist(),
                                 "full": g.state.tolist() if g.converged else None, "ok": False})
                    continue
                hist_f.append((s, g.state))
                t_kernel.append(c.seconds)
                rows.append({
                    "slope": s, "d_root": r, "reduced": c.state.tolist(), "full": g.state.tolist(),
                    "period_reduced": c.period, "period_full": g.period,
                    "state_diff": float(np.max(np.abs(c.state - g.state))), "period_diff": abs(c.period - g.period),
                    "stable": g.stable, "max_abs_multiplier": float(np.max(np.abs(g.multipliers))), "ok": True,
                    "reduced_s": secs, "reduced_kernel_s": c.seconds, "full_s": t_full[-1],
                })
    rows.sort(key=lambda x: (x["d_root"], x["slope"]))
    cost = {
        "reduced": {"unknowns": 2, "ode_order": 2, "quadrature": "step time T (e), 1 more component",
                    "rtol": REDUCED.rtol, "atol": REDUCED.atol,
                    "median_kernel_s": float(np.nanmedian([x for x in t_kernel])) if t_kernel else math.nan,
                    "events": "none (fixed interval theta in [a, c])", "median_s": float(np.median(t_red)),
                    "total_s": float(np.sum(t_red)), "search_at_start_s": t_search},
        "full": {"unknowns": model.section.dim, "ode_order": len(model.state_names),
                 "rtol": Integrator().rtol, "atol": Integrator().atol,
                 "events": f"{len(model.system.guard.phases)} directed events (arming + strike)",
                 "median_s": float(np.median(t_full)), "total_s": float(np.sum(t_full)), "failures": n_full_fail},
    }
    return {"rows": rows, "cost": cost}
