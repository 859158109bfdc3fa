"""Damped Newton on the k-stride map in section coordinates, as one compiled loop.

Solves R(z) = c(Pᵏ(ℓ(z))) − z = 0 with steps dz = −(DPᵏ_z − I)⁻¹ R and backtracking:
a trial point is accepted when the stride succeeds and ‖R‖ decreases by the Armijo
factor (1 − λ/4); otherwise λ is halved. Each evaluation gives the full-state
Jacobian DPᵏ (n tangents through the integrator and the event time), from which
DPᵏ_z = Dc · DPᵏ · Dℓ.

Converged: ‖R‖ ≤ tol (1 + ‖z‖∞); or, at the map's noise floor (the integration error
dominates R, so no step reduces it), when the full Newton step from z fails while ‖dz‖,
the distance to the fixed point to first order, is ≤ 10 tol (1 + ‖z‖∞) and ‖R‖ ≤ 10³ tol.
The loop is the generic ``cycles.solve.damped_newton``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..errors import UsageError
from ..hybrid.integrate import Integrator, StrideStatus
from ..maps.stride import iterate
from .floquet import section_jacobian
from .solve import NewtonStatus, damped_newton

__all__ = ["Newton", "NewtonStatus", "newton_kernel"]


class Newton(eqx.Module):
    """Options of the gait finder's damped Newton method.

    The options are checked here, once; they reach the compiled loop as runtime values
    (``limits``), so that a change of tolerance or iteration limit never recompiles.
    """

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
        if not (isinstance(self.max_cond, (int, float)) and not isinstance(self.max_cond, bool) and self.max_cond > 1):
            raise UsageError(f"Newton: max_cond must be a number > 1, got {self.max_cond!r}", "e.g. Newton(max_cond=1e13)")

    def limits(self) -> dict:
        """The options as arrays (tol, max_iter, min_damping, max_cond): traced kernel arguments
        (numpy, so that building them runs no program of its own)."""
        return {
            "tol": np.asarray(float(self.tol), dtype=np.float64),
            "max_iter": np.asarray(int(self.max_iter), dtype=np.int32),
            "min_damping": np.asarray(float(self.min_damping), dtype=np.float64),
            "max_cond": np.asarray(float(self.max_cond), dtype=np.float64),
        }


class _Eval(eqx.Module):
    R: jax.Array
    J_z: jax.Array
    J_full: jax.Array
    x: jax.Array
    times: jax.Array
    status: jax.Array
    domain_times: jax.Array


def evaluate(system, section, z, p, k: int, integ: Integrator) -> _Eval:
    """Residual, reduced and full Jacobians of Pᵏ at z (status from the k strides)."""
    x0 = section.lift(z, p)

    def full(x):
        it = iterate(system, x, p, k=k, integrator=integ)
        return it.x, (it.x, it.times, it.status, it.domain_times)

    J_full, (x_end, times, status, domain_times) = jax.jacfwd(full, has_aux=True)(x0)
    J_z = section_jacobian(section, z, x_end, J_full, p)
    R = section.chart(x_end, p) - z
    return _Eval(R, J_z, J_full, x_end, times, status, domain_times)


def newton_kernel(system, section, z0, p, k: int, integ: Integrator, limits: dict):
    """Run the whole Newton loop (``solve.damped_newton`` on R(z) = Pᵏ_z(z) − z, J = DPᵏ_z − I);
    ``limits`` is ``Newton.limits()`` (traced). Returns (z, evaluation at z, iterations,
    NewtonStatus, stride status of the last trial)."""
    eye = jnp.eye(z0.shape[0])

    def fn(z):
        ev = evaluate(system, section, z, p, k, integ)
        return ev.R, ev.J_z - eye, ev.status == StrideStatus.STRIKE, ev

    sol = damped_newton(fn, z0, tol=limits["tol"], max_iter=limits["max_iter"], min_damping=limits["min_damping"],
                        max_cond=limits["max_cond"], noise_floor=True)
    return sol.u, sol.aux, sol.iterations, sol.status, sol.last_aux.status
