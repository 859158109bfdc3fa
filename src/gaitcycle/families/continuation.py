"""Continuation of period-k gaits, with detection and location of special points.

``continuation(problem, algorithm, options)`` traces the branch G(z, λ) = 0 of
``families.kernel`` point by point. After each accepted point the test functions

    fold             ψ_F  = t_λ                     (the tangent's λ component)
    branch point     ψ_B  = det(DPᵏ_z − I)          (sign change without ψ_F changing)
    period doubling  ψ_PD = det(DPᵏ_z + I)
    Neimark–Sacker   ψ_NS = Π_{i<j} (μᵢμⱼ − 1)      (bialternate-product test)

are compared with the previous point's; a sign change is located by the Illinois
variant of regula falsi along the chord between the two points, each trial point
corrected back onto the branch, until the λ bracket is below ``locate_tol``. A
Neimark–Sacker candidate is kept only if a complex pair sits on |μ| = 1 there (else
it is a neutral saddle, μᵢμⱼ = 1 with real μ). The walker falling or a step period
above ``max_step_time`` while the step is refined below ``ds_min`` is a *fall*: the
loss of the gait, bracketed by the last gait and the first failed prediction.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..cycles.floquet import order_multipliers
from ..cycles.gait import Gait, GaitNotFound, find_gait
from ..hybrid.integrate import DEFAULT_INTEGRATOR, StrideStatus
from .branch import Branch, SpecialPoint
from .kernel import CorrectorStatus, correct, prefetch_correct
from .algorithms import ContinuationAlgorithm, PseudoArclength
from .problem import ContinuationOptions, GaitProblem

__all__ = ["continuation", "multipliers_of"]


def multipliers_of(Jz) -> np.ndarray:
    """Eigenvalues of DPᵏ_z by decreasing modulus (ties: positive imaginary part first)."""
    return order_multipliers(np.linalg.eigvals(Jz))


@dataclass
class _Rec:
    u: np.ndarray
    t: np.ndarray
    J: np.ndarray
    mu: np.ndarray
    states: np.ndarray
    times: np.ndarray
    iterations: int
    tests: dict

    @property
    def lam(self) -> float:
        return float(self.u[-1])


def _tests(J, t, mu, m):
    G_z = J[:, :m]
    eye = np.eye(m)
    ns = 1.0
    for i in range(m):
        for j in range(i + 1, m):
            ns *= mu[i] * mu[j] - 1.0
    return {
        "fold": float(t[-1]),
        "branch-point": float(np.linalg.det(G_z)),
        "period-doubling": float(np.linalg.det(G_z + 2.0 * eye)),
        "neimark-sacker": float(np.real(ns)) if m >= 2 else 1.0,
    }


_AT_CRITICAL = 0.05  # a located period doubling or branch point has a multiplier this close to -1 or +1


def _describe(kind: str, best: _Rec, m: int):
    """(note, eigenvector) of a located special point at its best record; None for a neutral saddle,
    or for a test function that changed sign through a pole (a multiplier passing through infinity,
    where det(DP − I ± I) changes sign with no multiplier near ∓1)."""
    note, vec = "", None
    mu = np.asarray(best.mu)
    if kind == "period-doubling" and not (mu.size and np.min(np.abs(mu + 1.0)) <= _AT_CRITICAL):
        return None
    if kind == "branch-point" and not (mu.size and np.min(np.abs(mu - 1.0)) <= _AT_CRITICAL):
        return None
    if kind == "period-doubling":
        vals, vecs = np.linalg.eig(best.J[:, :m] + np.eye(m))
        i = int(np.argmin(np.abs(vals + 1.0)))
        vec = np.real(vecs[:, i])
        vec = vec / np.linalg.norm(vec)
    if kind == "neimark-sacker":
        pair = [v for v in best.mu if abs(v.imag) > 1e-8 and abs(abs(v) - 1.0) < 1e-4]
        if not pair:
            return None
        note = f"angle {math.degrees(abs(np.angle(pair[0]))):.4f} deg"
    if kind == "fold":
        note = "the branch turns back in the parameter"
    return note, vec


def _crossed(a: _Rec, b: _Rec) -> list[str]:
    """The test functions that change sign from a to b (a branch point only where the fold's does not)."""
    sgn = lambda key: np.sign(a.tests[key]) != np.sign(b.tests[key])  # noqa: E731
    fold = sgn("fold")
    kinds = ["fold"] if fold else []
    if sgn("branch-point") and not fold:
        kinds.append("branch-point")
    return kinds + [kind for kind in ("period-doubling", "neimark-sacker") if sgn(kind)]


@dataclass(frozen=True)
class Failure:
    """Why a corrector point was refused: ``text`` for the user; ``stride`` when a stride failed
    (a fall, no strike, a step time over ``max_step_time``): the branch ends there in a fall."""

    text: str
    stride: bool = False


class Runner:
    """Host-side driver around the compiled corrector; holds the problem's fixed data."""

    def __init__(self, problem: GaitProblem, algorithm, options: ContinuationOptions, p, k):
        model = problem.model
        self.model, self.problem, self.alg, self.opts = model, problem, algorithm, options
        self.system, self.section, self.lens = model.system, model.section, problem.lens
        self.integ = problem.integrator or DEFAULT_INTEGRATOR
        self.p, self.k = p, int(k)
        self.m = model.section.dim
        self.w = algorithm.weights(self.m)
        self.e = np.zeros(self.m + 1)
        self.e[-1] = 1.0
        if self.k > options.kmax:
            raise ValueError(f"period k = {self.k} exceeds ContinuationOptions.kmax = {options.kmax}; raise kmax")
        self.calls = 0

    def corr(self, u_pred, c, t_ref, k=None, max_iter=None):
        self.calls += 1
        pt = correct(
            self.system,
            self.section,
            self.lens,
            self.integ,
            self.opts.kmax,
            jnp.asarray(u_pred, dtype=float),
            jnp.asarray(c, dtype=float),
            jnp.asarray(t_ref, dtype=float),
            jnp.asarray(self.w),
            self.p,
            jnp.asarray(self.k if k is None else k, dtype=jnp.int32),
            jnp.asarray(self.opts.tol, dtype=float),
            jnp.asarray(self.opts.max_iter if max_iter is None else max_iter, dtype=jnp.int32),
        )
        return jax.device_get(pt)

    def record(self, pt) -> _Rec:
        J = np.asarray(pt.J)
        mu = multipliers_of(J[:, : self.m] + np.eye(self.m))
        t = np.asarray(pt.tangent)
        return _Rec(np.asarray(pt.u), t, J, mu, np.asarray(pt.states), np.asarray(pt.times), int(pt.iterations), _tests(J, t, mu, self.m))

    def ok(self, pt) -> tuple[bool, "Failure"]:
        """(accepted, why not); a failed stride or a too long step is a loss of the gait."""
        status = CorrectorStatus.of(pt.status)
        if status != CorrectorStatus.CONVERGED:
            if status == CorrectorStatus.STRIDE_FAILED:
                why = StrideStatus.of(pt.stride_status).describe()
                if int(pt.stride_status) == StrideStatus.FELL and self.model.fall_text:
                    why += f" ({self.model.fall_text})"
                return False, Failure(why, stride=True)
            return False, Failure(status.describe())
        limit = self.opts.max_step_time
        times = np.asarray(pt.times)[: self.k]
        if limit is not None and np.any(np.isfinite(times)) and times[np.isfinite(times)].max() > limit:
            return False, Failure(f"the step time exceeded max_step_time = {limit:g}", stride=True)
        return True, Failure("")

    # ------------------------------------------------------------------ location
    def locate(self, a: _Rec, b: _Rec, kind: str, index: int) -> SpecialPoint | None:
        d = b.u - a.u
        c = self.w * d
        lo, hi = (0.0, a, a.tests[kind]), (1.0, b, b.tests[kind])
        tol = self.opts.locate_tol
        it = 0
        side = 0
        while it < self.opts.locate_max_iter:
            (sa, ra, fa), (sb, rb, fb) = lo, hi
            if abs(rb.lam - ra.lam) <= tol * (1.0 + abs(ra.lam)) or abs(sb - sa) < 1e-15:
                break
            s = (sa * fb - sb * fa) / (fb - fa) if fb != fa else 0.5 * (sa + sb)
            if not (min(sa, sb) < s < max(sa, sb)):
                s = 0.5 * (sa + sb)
            pt = self.corr(a.u + s * d, c, a.t)
            it += 1
            if not self.ok(pt)[0]:
                s = 0.5 * (sa + sb)
                pt = self.corr(a.u + s * d, c, a.t)
                it += 1
                if not self.ok(pt)[0]:
                    break
            r = self.record(pt)
            f = r.tests[kind]
            if f == 0.0:
                lo = hi = (s, r, f)
                break
            if np.sign(f) == np.sign(fa):  # Illinois: halve the retained end's value when a side repeats
                lo = (s, r, f)
                if side == -1:
                    hi = (hi[0], hi[1], 0.5 * hi[2])
                side = -1
            else:
                hi = (s, r, f)
                if side == +1:
                    lo = (lo[0], lo[1], 0.5 * lo[2])
                side = +1
        (sa, ra, fa), (sb, rb, fb) = lo, hi
        fa_true, fb_true = ra.tests[kind], rb.tests[kind]
        w_a = fb_true / (fb_true - fa_true) if fb_true != fa_true else 0.5
        lam = w_a * ra.lam + (1.0 - w_a) * rb.lam
        best = ra if abs(fa_true) <= abs(fb_true) else rb
        described = _describe(kind, best, self.m)
        if described is None:
            return None  # a neutral saddle (real μᵢμⱼ = 1) or a pole: no special point
        note, vec = described
        return SpecialPoint(
            kind=kind,
            param=float(lam),
            bracket=(min(ra.lam, rb.lam), max(ra.lam, rb.lam)),
            index=index,
            state=self._state(best),
            section_state=best.u[:-1].copy(),
            multipliers=best.mu,
            eigenvector=vec,
            test=(fa_true, fb_true),
            iterations=it,
            note=note,
        )

    def _state(self, r: _Rec) -> np.ndarray:
        return np.asarray(r.states[0])

    def detect(self, a: _Rec, b: _Rec, index: int) -> list[SpecialPoint]:
        found = [sp for sp in (self.locate(a, b, kind, index) for kind in _crossed(a, b)) if sp is not None]
        return sorted(found, key=lambda sp: abs(sp.param - a.lam))

    # ------------------------------------------------------------------ main loop
    def run(self, first: _Rec, progress: Callable | None = None, origin: dict | None = None) -> Branch:
        """The main loop: predict and constrain (the algorithm), correct, check, detect, adapt ds."""
        opts, alg = self.opts, self.alg
        direction = 1.0 if opts.ds > 0 else -1.0
        ds = abs(opts.ds)
        recs = [first]
        arclen = [0.0]
        special: list[SpecialPoint] = []
        stop = ""
        while True:
            if len(recs) >= opts.max_points:
                stop = f"reached max_points = {opts.max_points}"
                break
            a = recs[-1]
            u_pred, c = alg.predict(recs, direction, ds, self.w)
            u_pred, c, at_bound = self._clip(a, u_pred, c)
            pt = alg.correct(self.corr, u_pred, c, a)
            good, why = self.ok(pt)
            r = self.record(pt) if good else None
            if good and at_bound is None:
                why = Failure(alg.check(a, r, self.w, opts))
                good = not why.text
            if not good:
                ds *= opts.shrink
                if ds < opts.ds_min:
                    stop = self._lost(a, u_pred, why, len(recs) - 1, special)
                    break
                continue
            if opts.detect:
                new = self.detect(a, r, len(recs) - 1)
                special.extend(new)
            arclen.append(arclen[-1] + float(np.sqrt(np.sum(self.w * (r.u - a.u) ** 2))))
            recs.append(r)
            if progress is not None:
                progress(len(recs), r.lam)
            if opts.detect and any(sp.kind in opts.stop_at for sp in new):
                stop = "stopped at " + ", ".join(sp.kind for sp in new if sp.kind in opts.stop_at)
                break
            if at_bound is not None:
                stop = f"reached the bound {self.lens.name} = {at_bound:g}"
                break
            if r.iterations <= opts.fast_iter:
                ds = min(ds * opts.grow, opts.ds_max)
            elif r.iterations > opts.fast_iter + 2:
                ds = max(ds * opts.shrink, opts.ds_min)
        return self.branch(recs, arclen, special, stop, origin or {})

    def _clip(self, a: _Rec, u_pred, c):
        """A prediction beyond [p_min, p_max] is pulled back along the chord to the bound, λ fixed there."""
        opts = self.opts
        if not (u_pred[-1] > opts.p_max or u_pred[-1] < opts.p_min):
            return u_pred, c, None
        bound = opts.p_max if u_pred[-1] > opts.p_max else opts.p_min
        frac = (bound - a.lam) / (u_pred[-1] - a.lam)
        u_pred = a.u + frac * (u_pred - a.u)
        u_pred[-1] = bound
        return u_pred, self.e, bound

    def _lost(self, a: _Rec, u_pred, why: "Failure", index: int, special: list) -> str:
        """The stop reason when the step fell below ds_min; a failed stride there is a fall (a special point)."""
        if not why.stride:
            return f"step size below ds_min = {self.opts.ds_min:g}: {why.text}"
        note = why.text
        special.append(SpecialPoint(
            kind="fall", param=a.lam, bracket=(min(a.lam, float(u_pred[-1])), max(a.lam, float(u_pred[-1]))),
            index=index, state=self._state(a), section_state=a.u[:-1].copy(), multipliers=a.mu, test=(0.0, 1.0),
            note=note))
        return "loss of the gait: " + note

    def branch(self, recs, arclen, special, stop, origin) -> Branch:
        k = self.k
        return Branch(
            model=self.model.name,
            param_name=self.lens.name,
            k=k,
            params={a: float(np.asarray(b)) for a, b in self.p.items() if np.ndim(b) == 0},
            state_names=tuple(self.model.state_names),
            section_names=tuple(self.section.names),
            param=np.array([r.lam for r in recs]),
            orbit=np.stack([r.states[:k] for r in recs]),
            section_state=np.stack([r.u[:-1] for r in recs]),
            period=np.array([float(np.sum(r.times[:k])) for r in recs]),
            step_times=np.stack([r.times[:k] for r in recs]),
            multipliers=np.stack([r.mu for r in recs]),
            stable=np.array([bool(np.max(np.abs(r.mu)) < 1.0) for r in recs]),
            arclength=np.asarray(arclen),
            iterations=np.array([r.iterations for r in recs]),
            special_points=tuple(special),
            stop_reason=stop,
            origin=origin,
        )


def _start(problem: GaitProblem):
    """(params, section state, k) of the first gait."""
    model = problem.model
    if isinstance(problem.start, Gait):
        g = problem.start
        if not g.converged:
            raise ValueError(f"GaitProblem: the start gait did not converge ({g.reason}); pass a converged Gait")
        return model.make_params(g.params), np.asarray(g.section_state), g.k
    if problem.start is None:
        g = find_gait(model, params=problem.params, gait=problem.gait, k=problem.k, integrator=problem.integrator)
        return model.make_params(g.params), np.asarray(g.section_state), g.k
    x = np.asarray(problem.start, dtype=float)
    n = len(model.state_names)
    if x.shape != (n,):
        raise ValueError(f"GaitProblem: start must be a Gait or a full state of {n} values, got shape {x.shape}")
    p = model.make_params(problem.params)
    return p, np.asarray(model.section.chart(jnp.asarray(x), p)), int(problem.k or 1)


def continuation(
    problem: GaitProblem,
    algorithm: ContinuationAlgorithm | None = None,
    options: ContinuationOptions | None = None,
    *,
    progress: Callable[[int, float], None] | None = None,
) -> Branch:
    """Continue ``problem``'s gait with ``algorithm``; returns the Branch and its special points.

    The first point is corrected at the start parameter with λ fixed; GaitNotFound
    is raised if that fails. ``progress(n_points, λ)`` is called after each point.
    """
    algorithm = algorithm or PseudoArclength()
    options = options or ContinuationOptions()
    if not isinstance(algorithm, ContinuationAlgorithm):
        raise ValueError(f"algorithm must be PseudoArclength(...) or Natural(), got {algorithm!r}")
    if not isinstance(problem, GaitProblem):
        raise ValueError(f"problem must be a GaitProblem, got {type(problem).__name__}")
    model = problem.model
    try:  # the corrector compiles on the second core while the first gait is found
        prefetch_correct(model.system, model.section, problem.lens, problem.integrator or DEFAULT_INTEGRATOR, options.kmax,
                         algorithm.weights(model.section.dim), model.make_params(problem.params))
    except Exception:  # a hint only: _start reports what is wrong with the problem
        pass
    p, z0, k = _start(problem)
    try:
        lam0 = float(problem.lens.get(p))
    except (KeyError, TypeError):
        raise ValueError(f"parameter {problem.lens.name!r} is not a leaf of the model's parameters") from None
    if not (options.p_min <= lam0 <= options.p_max):
        raise ValueError(
            f"the start value {problem.lens.name} = {lam0:g} lies outside the bounds [{options.p_min:g}, {options.p_max:g}]"
        )
    runner = Runner(problem, algorithm, options, p, k)
    u0 = np.concatenate([z0, [lam0]])
    pt = runner.corr(u0, runner.e, np.sign(options.ds) * runner.e)
    good, why = runner.ok(pt)
    if not good:
        raise GaitNotFound(
            f"no period-{k} gait at {problem.lens.name} = {lam0:g}: {why.text}",
            "start from a converged gait (find_gait) or closer to one",
        )
    return runner.run(runner.record(pt), progress, {"start": float(lam0)})


_Runner = Runner  # the former private name (families.switching used it)
