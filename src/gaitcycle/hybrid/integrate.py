"""Integration of the flow up to the armed guard, with diffrax and event root finding.

Each arming crossing and the guard itself is one diffrax solve that stops at a
directed event; the event time is located by Newton's method on the solver's dense
interpolant (optimistix), so derivatives of the strike time and state follow by
forward-mode autodiff (``diffrax.ForwardMode``) through the steps and the root find.
"""

from __future__ import annotations

import enum
import math
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp

from ..errors import UsageError
from .system import UP, HybridSystem

if TYPE_CHECKING:  # for the annotation only: diffrax is imported where a solve is traced
    import diffrax

__all__ = ["Integrator", "StrideStatus", "flow_to_guard"]


class StrideStatus(enum.IntEnum):
    """Outcome of one stride, carried as an integer array so batches never raise."""

    STRIKE = 0  #: the armed guard was reached
    FELL = 1  #: the fall predicate crossed zero first
    NO_STRIKE = 2  #: no strike before the time limit ``t_max``
    SOLVER_FAILED = 3  #: the ODE solver gave up (max_steps, or a non-finite state)

    def describe(self) -> str:
        return {
            0: "strike reached",
            1: "the walker fell before the next strike",
            2: "no strike within the time limit",
            3: "the ODE solver failed (step limit reached or non-finite state)",
        }[int(self)]


def _dopri8():
    import diffrax  # imported on first use: a warm process that loads disk kernels never needs it

    return diffrax.Dopri8()


class Integrator(eqx.Module):
    """How strides are integrated: solver, tolerances, time limit and step budget.

    Defaults give about 1e-11 error in the strike state for the simplest walker.
    """

    solver: diffrax.AbstractSolver = eqx.field(static=True, default_factory=_dopri8)
    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-12)
    t_max: float = eqx.field(static=True, default=20.0)
    max_steps: int = eqx.field(static=True, default=4096)

    def __check_init__(self):
        num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)  # noqa: E731
        if not (num(self.rtol) and 0 < self.rtol < 1):
            raise UsageError(f"Integrator: rtol must be a number in (0, 1), got {self.rtol!r}", "e.g. Integrator(rtol=1e-10)")
        if not (num(self.atol) and self.atol > 0):
            raise UsageError(f"Integrator: atol must be a finite positive number, got {self.atol!r}", "e.g. Integrator(atol=1e-12)")
        if not (num(self.t_max) and self.t_max > 0):
            raise UsageError(f"Integrator: t_max must be a finite positive number, got {self.t_max!r}", "e.g. Integrator(t_max=20.0)")
        if not (isinstance(self.max_steps, int) and not isinstance(self.max_steps, bool) and self.max_steps > 0):
            raise UsageError(f"Integrator: max_steps must be a positive int, got {self.max_steps!r}", "e.g. Integrator(max_steps=4096)")


def _phase(system: HybridSystem, integ: Integrator, x0, t0, p, crossing, dense: int):
    """Integrate from (t0, x0) until ``crossing`` or a fall; return (t, x, status, samples)."""
    import diffrax
    import optimistix as optx

    term = diffrax.ODETerm(lambda t, x, args: system.flow(x, args))
    surface = crossing.surface
    conds = [lambda t, y, args, **kw: surface(y, args)]
    dirs = [crossing.direction == UP]
    if system.fall is not None:
        fall = system.fall
        conds.append(lambda t, y, args, **kw: fall(y, args))
        dirs.append(True)
    root = optx.Newton(rtol=1e-14, atol=1e-14)
    event = diffrax.Event(tuple(conds), root_finder=root, direction=tuple(dirs))
    saveat = diffrax.SaveAt(t1=True, dense=bool(dense))
    sol = diffrax.diffeqsolve(
        term,
        integ.solver,
        t0,
        integ.t_max,
        None,
        x0,
        args=p,
        saveat=saveat,
        stepsize_controller=diffrax.PIDController(rtol=integ.rtol, atol=integ.atol),
        event=event,
        adjoint=diffrax.ForwardMode(),
        max_steps=integ.max_steps,
        throw=False,
    )
    t_end, x_end = sol.ts[-1], sol.ys[-1]
    hit = sol.event_mask[0]
    fell = sol.event_mask[1] if system.fall is not None else jnp.asarray(False)
    ok_run = (sol.result == diffrax.RESULTS.successful) | (sol.result == diffrax.RESULTS.event_occurred)
    finite = jnp.all(jnp.isfinite(x_end))
    status = jnp.where(
        ~finite | ~ok_run,
        StrideStatus.SOLVER_FAILED,
        jnp.where(hit, StrideStatus.STRIKE, jnp.where(fell, StrideStatus.FELL, StrideStatus.NO_STRIKE)),
    )
    samples = None
    if dense:
        ts = t0 + (t_end - t0) * jnp.linspace(0.0, 1.0, dense)
        samples = (ts, jax.vmap(sol.evaluate)(ts))
    return t_end, x_end, status.astype(jnp.int32), samples


def flow_to_guard(system: HybridSystem, x0, p, integ: Integrator, dense: int = 0):
    """Flow from x0 at t = 0 to the armed guard.

    Returns ``(t_strike, x_minus, status, samples)``. With ``dense = n > 0``,
    ``samples = (ts, xs, valid)`` holds n equally spaced points of each phase, with
    shapes (phases, n), (phases, n, dim) and (phases,); ``valid`` is False for the
    phases after a failed one, which start from its end state and mean nothing.

    An integrator object that defines its own ``flow_to_guard(system, x0, p, dense)``
    method (another stepper with the same contract) is used instead of diffrax.
    """
    if hasattr(integ, "flow_to_guard"):
        return integ.flow_to_guard(system, x0, p, dense)
    t = jnp.asarray(0.0, dtype=jnp.result_type(float))
    x = x0
    status = jnp.asarray(StrideStatus.STRIKE, dtype=jnp.int32)
    all_ts, all_xs, valid = [], [], []
    for crossing in system.guard.phases:
        ok = status == StrideStatus.STRIKE
        valid.append(ok)
        t_start = jnp.where(ok, t, 0.0)  # a failed phase ran to t_max: restart so t0 < t1
        t_new, x_new, st, samples = _phase(system, integ, x, t_start, p, crossing, dense)
        t = jnp.where(ok, t_new, t)
        x = jnp.where(ok, x_new, x)
        status = jnp.where(ok, st, status)
        if dense:
            all_ts.append(samples[0])
            all_xs.append(samples[1])
    samples = (jnp.stack(all_ts), jnp.stack(all_xs), jnp.stack(valid)) if dense else None
    return t, x, status, samples
