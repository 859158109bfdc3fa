"""Damped Newton on the k-stride map in section coordinates, as one compiled loop.

Solves R(z) = c(Pᵏ(ℓ(z))) − z = 0 with steps dz = −(DPᵏ_z − I)⁻¹ R and backtracking:
a trial point is accepted when the stride succeeds and ‖R‖ decreases by the Armijo
factor (1 − λ/4); otherwise λ is halved. Each evaluation gives the full-state
Jacobian DPᵏ (n tangents through the integrator and the event time), from which
DPᵏ_z = Dc · DPᵏ · Dℓ.

Converged: ‖R‖ ≤ tol (1 + ‖z‖∞); or, at the map's noise floor (the integration error
dominates R, so no step reduces it), when the full Newton step from z fails while ‖dz‖,
the distance to the fixed point to first order, is ≤ 10 tol (1 + ‖z‖∞) and ‖R‖ ≤ 10³ tol.
"""

from __future__ import annotations

import enum

import equinox as eqx
import jax
import jax.numpy as jnp

from ..errors import UsageError
from ..hybrid.integrate import Integrator, StrideStatus
from ..maps.stride import _iterate
from .floquet import section_jacobian

__all__ = ["Newton", "NewtonStatus", "newton_kernel"]


class NewtonStatus(enum.IntEnum):
    CONVERGED = 0
    FELL_AT_GUESS = 1  #: the first k strides from the guess do not all end in a strike
    LINE_SEARCH_FAILED = 2  #: no step along the Newton direction reduced the residual
    SINGULAR = 3  #: DPᵏ − I is singular (a multiplier at +1: a fold, or a family)
    MAX_ITER = 4  #: still not converged after max_iter Newton steps


class Newton(eqx.Module):
    """Options of the gait finder's damped Newton method."""

    tol: float = eqx.field(static=True, default=1e-10)
    max_iter: int = eqx.field(static=True, default=30)
    min_damping: float = eqx.field(static=True, default=1.0 / 1024)
    max_cond: float = eqx.field(static=True, default=1e13)

    def __check_init__(self):
        if not (isinstance(self.tol, (int, float)) and not isinstance(self.tol, bool) and 0 < self.tol < float("inf")):
            raise UsageError(f"Newton: tol must be a finite positive number, got {self.tol!r}", "e.g. Newton(tol=1e-10)")
        if not (isinstance(self.max_iter, int) and not isinstance(self.max_iter, bool) and self.max_iter >= 1):
            raise UsageError(f"Newton: max_iter must be an int ≥ 1, got {self.max_iter!r}", "e.g. Newton(max_iter=30)")
        if not (isinstance(self.min_damping, (int, float)) and 0 < self.min_damping <= 1):
            raise UsageError(f"Newton: min_damping must be in (0, 1], got {self.min_damping!r}", "e.g. Newton(min_damping=1/1024)")


class _Eval(eqx.Module):
    R: jax.Array
    J_z: jax.Array
    J_full: jax.Array
    x: jax.Array
    times: jax.Array
    status: jax.Array


def evaluate(system, section, z, p, k: int, integ: Integrator) -> _Eval:
    """Residual, reduced and full Jacobians of Pᵏ at z (status from the k strides)."""
    x0 = section.lift(z, p)

    def full(x):
        x_end, times, status = _iterate(system, x, p, k, integ)
        return x_end, (x_end, times, status)

    J_full, (x_end, times, status) = jax.jacfwd(full, has_aux=True)(x0)
    J_z = section_jacobian(section, z, x_end, J_full, p)
    R = section.chart(x_end, p) - z
    return _Eval(R, J_z, J_full, x_end, times, status)


def newton_kernel(system, section, z0, p, k: int, integ: Integrator, opts: Newton):
    """Run the whole Newton loop; returns (z, evaluation at z, iterations, NewtonStatus)."""
    m = z0.shape[0]
    eye = jnp.eye(m)

    def direction(ev):
        A = ev.J_z - eye
        dz = jnp.linalg.solve(A, -ev.R)
        svals = jnp.linalg.svd(A, compute_uv=False)
        singular = (svals[-1] * opts.max_cond < svals[0]) | ~jnp.all(jnp.isfinite(dz))
        return jnp.where(jnp.isfinite(dz), dz, 0.0), singular

    def scale(z):
        return 1.0 + jnp.max(jnp.abs(z))

    ev0 = evaluate(system, section, z0, p, k, integ)
    rn0 = jnp.linalg.norm(ev0.R)
    dz0, sing0 = direction(ev0)
    ok0 = (ev0.status == StrideStatus.STRIKE) & jnp.isfinite(rn0)
    status0 = jnp.where(
        ~ok0,
        NewtonStatus.FELL_AT_GUESS,
        jnp.where(rn0 <= opts.tol * scale(z0), NewtonStatus.CONVERGED, jnp.where(sing0, NewtonStatus.SINGULAR, -1)),
    )
    # carry: z, ev, rnorm, dz, lam, iterations, status (-1 while running), last trial status
    init = (z0, ev0, rn0, dz0, jnp.asarray(1.0), jnp.asarray(0), status0.astype(jnp.int32), ev0.status)

    def cond(c):
        return c[6] < 0

    def body(c):
        z, ev, rn, dz, lam, it, _, _ = c
        zt = z + lam * dz
        evt = evaluate(system, section, zt, p, k, integ)
        rnt = jnp.linalg.norm(evt.R)
        good = (evt.status == StrideStatus.STRIKE) & jnp.isfinite(rnt) & (rnt <= (1.0 - 0.25 * lam) * rn)
        dzt, singt = direction(evt)
        it_new = jnp.where(good, it + 1, it)
        z_n = jnp.where(good, zt, z)
        ev_n = jax.tree.map(lambda a, b: jnp.where(good, a, b), evt, ev)
        rn_n = jnp.where(good, rnt, rn)
        dz_n = jnp.where(good, dzt, dz)
        lam_n = jnp.where(good, 1.0, 0.5 * lam)
        tiny_step = jnp.linalg.norm(lam * dz) <= 1e-13 * scale(zt)
        converged = good & ((rnt <= opts.tol * scale(zt)) | (tiny_step & (rnt <= 1e3 * opts.tol * scale(zt))))
        # at the map's noise floor: the full Newton step from z fails to reduce a residual that the
        # integration error already dominates, while the step itself, the distance to the fixed
        # point to first order, is within ten tolerances; z is the answer (an xtol criterion)
        floor = (~good & (lam == 1.0) & (jnp.linalg.norm(dz) <= 10.0 * opts.tol * scale(z))
                 & (rn <= 1e3 * opts.tol * scale(z)))
        converged = converged | floor
        status = jnp.where(
            converged,
            NewtonStatus.CONVERGED,
            jnp.where(
                good & singt,
                NewtonStatus.SINGULAR,
                jnp.where(
                    lam_n < opts.min_damping,
                    NewtonStatus.LINE_SEARCH_FAILED,
                    jnp.where(it_new >= opts.max_iter, NewtonStatus.MAX_ITER, -1),
                ),
            ),
        )
        return (z_n, ev_n, rn_n, dz_n, lam_n, it_new, status.astype(jnp.int32), evt.status)

    z, ev, rn, _, _, it, status, last_trial = jax.lax.while_loop(cond, body, init)
    return z, ev, it, status, last_trial
