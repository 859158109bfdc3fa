"""One damped Newton method, as one compiled loop: the engine of every root solve in gaitcycle.

Solves R(u) = 0 for u ∈ Rᵐ from u₀ with steps du = −J(u)⁻¹ R(u), J = ∂R/∂u, and
backtracking: a trial point u + λ du is accepted when its evaluation succeeds (``ok``)
and the Armijo condition ‖R(u + λ du)‖ ≤ (1 − λ/4) ‖R(u)‖ holds; otherwise λ is halved,
and the search fails once λ < ``min_damping``. After an accepted step λ = 1 again.

Converged: ‖R‖ ≤ tol · s(u), with s(u) = 1 + ‖u‖∞ (``relative=True``) or s = 1. With
``noise_floor=True`` also when the residual is at the map's noise floor (integration
error dominates R, so no step reduces it): an accepted step shorter than 10⁻¹³ s(u) with
‖R‖ ≤ 10³ tol s(u), or a full step (λ = 1) from u that fails while ‖du‖, the distance
to the root to first order, is ≤ 10 tol s(u) and ‖R(u)‖ ≤ 10³ tol s(u) (an xtol
criterion). Singular: J's condition number σ_max/σ_min exceeds ``max_cond`` or the
step is not finite (only when ``max_cond`` is given; else a non-finite step is replaced
by 0 and the line search fails).

Used by the gait finder (``cycles.newton``, R = Pᵏ_z(z) − z), the reduced VHC search
(``theory.vhc.search``, R = the residuals of (28)) and the torso identification
(``theory.torso3.identify``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from ..hybrid.status import Status

__all__ = ["NewtonSolution", "NewtonStatus", "damped_newton"]


class NewtonStatus(Status):
    """Outcome of ``damped_newton``; each member carries its message (``describe()``)."""

    CONVERGED = 0, "converged"
    #: the evaluation at the guess fails (for the stride map: the k strides do not all strike)
    FELL_AT_GUESS = 1, "the residual cannot be evaluated at the guess"
    #: no step along the Newton direction reduced the residual
    LINE_SEARCH_FAILED = 2, "Newton's method diverged: no damped step reduced the residual"
    #: J is singular (for the stride map, DPᵏ − I: a multiplier at +1, a fold or a family)
    SINGULAR = 3, "the Jacobian is singular"
    #: still not converged after max_iter Newton steps (or max_evals evaluations)
    MAX_ITER = 4, "Newton's method did not converge in the iteration limit"


class NewtonSolution(eqx.Module):
    """The result of ``damped_newton``: the last accepted point and its evaluation.

    ``aux``: the evaluation's auxiliary data at ``u``; ``last_aux``: that of the last
    trial point (accepted or not), which says why a failed search failed.
    ``iterations``: accepted steps; ``evaluations``: all evaluations, the guess included.
    """

    u: jax.Array
    residual: jax.Array
    aux: Any
    last_aux: Any
    iterations: jax.Array
    evaluations: jax.Array
    status: jax.Array


def damped_newton(
    fn: Callable,
    u0,
    *,
    tol: float,
    max_iter: int,
    min_damping: float = 1.0 / 1024,
    max_cond: float | None = None,
    relative: bool = True,
    noise_floor: bool = False,
    max_evals: int | None = None,
) -> NewtonSolution:
    """Damped Newton on ``fn(u) -> (R, J, ok, aux)`` from ``u0``, traceable (one ``lax.while_loop``).

    ``J`` is ∂R/∂u (for instance from ``jax.jacfwd`` with ``has_aux``), ``ok`` a boolean
    saying that the evaluation succeeded (a failed trial is rejected like one that does
    not decrease ‖R‖), ``aux`` any pytree kept with the accepted point. The criteria are
    in the module docstring; the status is a ``NewtonStatus``.
    """

    def scale(u):
        return 1.0 + jnp.max(jnp.abs(u)) if relative else 1.0

    def direction(R, J):
        du = jnp.linalg.solve(J, -R)
        if max_cond is None:
            singular = jnp.asarray(False)
        else:
            svals = jnp.linalg.svd(J, compute_uv=False)
            singular = (svals[-1] * max_cond < svals[0]) | ~jnp.all(jnp.isfinite(du))
        return jnp.where(jnp.isfinite(du), du, 0.0), singular

    def evals_exhausted(n):
        return jnp.asarray(False) if max_evals is None else n >= max_evals

    # fn is traced and compiled once: the guess is the loop's first trial (``first``), not an
    # evaluation before the loop (which doubled the program: the whole stride map and its Jacobian);
    # its aux's shapes come from the trace that the loop's body reuses (``jax.jit``'s cache)
    fn = jax.jit(fn)
    u0 = jnp.asarray(u0)
    aux_shape = jax.eval_shape(fn, u0)[3]
    aux_zero = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), aux_shape)
    zero = jnp.zeros((), jnp.result_type(u0.dtype, float))
    # carry: u, aux, ‖R‖, du, λ, iterations, evaluations, status (−1 while running), last trial's aux, first
    init = (u0, aux_zero, zero, jnp.zeros_like(u0), jnp.asarray(1.0), jnp.asarray(0), jnp.asarray(0),
            jnp.asarray(-1, jnp.int32), aux_zero, jnp.asarray(True))

    def cond(c):
        return c[7] < 0

    def body(c):
        u, aux, rn, du, lam, it, ne, _, _, first = c
        ut = jnp.where(first, u, u + lam * du)
        Rt, Jt, okt, auxt = fn(ut)
        rnt = jnp.linalg.norm(Rt)
        dut, singt = direction(Rt, Jt)
        # the guess: accepted as it is, or the search ends at once
        ok0 = okt & jnp.isfinite(rnt)
        status0 = jnp.where(
            ~ok0,
            NewtonStatus.FELL_AT_GUESS,
            jnp.where(rnt <= tol * scale(ut), NewtonStatus.CONVERGED,
                      jnp.where(singt, NewtonStatus.SINGULAR, jnp.where(evals_exhausted(1), NewtonStatus.MAX_ITER, -1))),
        )
        at_guess = (ut, auxt, rnt, dut, jnp.ones_like(lam), jnp.zeros_like(it), jnp.ones_like(ne),
                    status0.astype(jnp.int32), auxt, jnp.asarray(False))
        # a trial step u + λ du
        good = okt & jnp.isfinite(rnt) & (rnt <= (1.0 - 0.25 * lam) * rn)
        it_new = jnp.where(good, it + 1, it)
        ne_new = ne + 1
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(good, a, b), new, old)  # noqa: E731
        lam_n = jnp.where(good, 1.0, 0.5 * lam)
        converged = good & (rnt <= tol * scale(ut))
        if noise_floor:
            tiny_step = jnp.linalg.norm(lam * du) <= 1e-13 * scale(ut)
            converged = converged | (good & tiny_step & (rnt <= 1e3 * tol * scale(ut)))
            # at the noise floor: the full step from u fails to reduce a residual that the
            # integration error already dominates, while the step itself, the distance to
            # the root to first order, is within ten tolerances; u is the answer
            floor = (~good & (lam == 1.0) & (jnp.linalg.norm(du) <= 10.0 * tol * scale(u))
                     & (rn <= 1e3 * tol * scale(u)))
            converged = converged | floor
        status = jnp.where(
            converged,
            NewtonStatus.CONVERGED,
            jnp.where(
                good & singt,
                NewtonStatus.SINGULAR,
                jnp.where(
                    lam_n < min_damping,
                    NewtonStatus.LINE_SEARCH_FAILED,
                    jnp.where((it_new >= max_iter) | evals_exhausted(ne_new), NewtonStatus.MAX_ITER, -1),
                ),
            ),
        )
        stepped = (keep(ut, u), keep(auxt, aux), keep(rnt, rn), keep(dut, du), lam_n, it_new, ne_new,
                   status.astype(jnp.int32), auxt, jnp.asarray(False))
        return jax.tree.map(lambda a, b: jnp.where(first, a, b), at_guess, stepped)

    u, aux, rn, _, _, it, ne, status, last_aux, _ = jax.lax.while_loop(cond, body, init)
    return NewtonSolution(u, rn, aux, last_aux, it, ne, status)
