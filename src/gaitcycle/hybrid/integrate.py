"""Integration of the flow up to the armed guard, with a diffrax solver and grazing-aware events.

The stride is one loop over diffrax solver steps (``solver.step``, diffrax's PID
controller) through all the arming phases and the guard. Each accepted step is examined
on the solver's dense interpolant for the first crossing by the rule of
``hybrid.crossing`` (diffrax's ``Event`` sees the sign only at step ends, and would miss a
dip through the guard and back within one step); the event time is located by Newton's
method on the interpolant and carries its implicit-function tangent, so derivatives of
the strike time and state follow by forward-mode autodiff through the steps.
"""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp

from .._kernels import Deferred
from ..errors import UsageError
from .status import Status
from .system import UP, HybridSystem
from .tangents import flat, primed_jvp

if TYPE_CHECKING:  # for the annotation only: diffrax is imported where a solve is traced
    import diffrax

__all__ = ["DEFAULT_INTEGRATOR", "AbstractIntegrator", "Integrator", "StrideStatus", "around", "fell_on_entry", "flow_to_guard", "solver_of", "walk_by_strides"]


class StrideStatus(Status):
    """Outcome of one stride, carried as an integer array so batches never raise; each
    member carries its message (``StrideStatus.FELL.describe()``)."""

    STRIKE = 0, "strike reached"  #: the armed guard was reached
    FELL = 1, "the walker fell before the next strike"  #: the fall predicate crossed zero first
    NO_STRIKE = 2, "no strike within the time limit"  #: no strike before the time limit ``t_max``
    #: the ODE solver gave up (max_steps, or a non-finite state)
    SOLVER_FAILED = 3, "the ODE solver failed (step limit reached or non-finite state)"


_RUNNING = -1
_DT0 = 0.01


def _dopri8():
    import diffrax  # imported on first use: a warm process that loads disk kernels never needs it

    return diffrax.Dopri8()


def solver_of(integ) -> diffrax.AbstractSolver:
    """``integ.solver``, the diffrax solver of the event-free helpers (``flow_map``,
    ``saltation_jacobian``, the VHC's reduced ODE); ``Integrator``'s default None is Dopri8."""
    return _dopri8() if integ.solver is None else integ.solver


def _number(v) -> bool:
    """A finite real number; a bool is not one (``True`` is an int to Python, never a tolerance)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _first_step_count(x0, integ):
    """0, or for a start state that is not finite the step budget less one, so that the stride
    ends with SOLVER_FAILED at its first step instead of shrinking a NaN step to the budget (a
    lane of a domain that an earlier domain's failure entered with NaN frees itself at once)."""
    return jnp.where(jnp.all(jnp.isfinite(jax.lax.stop_gradient(x0))), 0, integ.max_steps - 1).astype(jnp.int32)


def check_dense(dense, who: str) -> int:
    """``dense``, the number of samples per phase, as an int >= 0 (0: none)."""
    if not (isinstance(dense, int) and not isinstance(dense, bool) and dense >= 0):
        raise UsageError(f"{who}: dense must be an int >= 0, got {dense!r}", "e.g. dense=60, or 0 for no samples")
    return dense


class AbstractIntegrator(eqx.Module):
    """How strides are integrated: the strategy behind ``stride``, ``stride_batch`` and ``simulate``.

    An integrator has tolerances ``rtol``, ``atol``, a time limit ``t_max`` and a step budget
    ``max_steps`` (checked here, once, for every integrator), the diffrax ``solver`` that the
    event-free helpers (``flow_map``, ``saltation_jacobian``) use, and

    - ``flow_to_guard(system, x0, p, dense)``: flow from (0, x0) to the armed guard or a
      fall; returns ``(t_strike, x_minus, status, samples)`` (see :func:`flow_to_guard`);
    - ``flow_to_guard_batch(system, xs, p, lanes)``: ``(t, x_minus, status)`` for every row of
      xs (N, n). The default is ``vmap`` of ``flow_to_guard``; a stepper with a better batch
      (``LeanDOP853``: lanes refilled as strides end) overrides it;
    - ``walk_batch(system, xs, p, visit, memory, max_strides, lanes)``: every row walked stride
      after stride until ``visit`` stops it (a basin's chunk). The default walks a stride at a
      time; ``LeanDOP853`` refills a lane with the next row as soon as its row stops.

    ``rtol``, ``atol`` and ``t_max`` are the Module's pytree leaves, runtime values: a kernel
    compiled for one tolerance serves every other (``disk_jit`` and ``stride_batch`` pass them
    as arguments). ``max_steps``, the solver and the stepper's options are static fields: a
    change of them is a new kernel.

    As diffrax's ``AbstractSolver``: abstract or final, nothing asks ``hasattr``.
    """

    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]
    t_max: eqx.AbstractVar[float]
    max_steps: eqx.AbstractVar[int]

    def __check_init__(self):
        who = type(self).__name__
        if not (_number(self.rtol) and 0 < self.rtol < 1):
            raise UsageError(f"{who}: rtol must be a number in (0, 1), got {self.rtol!r}", f"e.g. {who}(rtol=1e-10)")
        if not (_number(self.atol) and self.atol > 0):
            raise UsageError(f"{who}: atol must be a finite positive number, got {self.atol!r}", f"e.g. {who}(atol=1e-12)")
        if not (_number(self.t_max) and self.t_max > 0):
            raise UsageError(f"{who}: t_max must be a finite positive number, got {self.t_max!r}", f"e.g. {who}(t_max=20.0)")
        if not (isinstance(self.max_steps, int) and not isinstance(self.max_steps, bool) and self.max_steps > 0):
            raise UsageError(f"{who}: max_steps must be a positive int, got {self.max_steps!r}", f"e.g. {who}(max_steps=4096)")

    @abc.abstractmethod
    def flow_to_guard(self, system: HybridSystem, x0, p, dense: int = 0):
        """``(t_strike, x_minus, status, samples)``: the contract of :func:`flow_to_guard`."""

    def flow_to_guard_batch(self, system: HybridSystem, xs, p, lanes: int = 1024):
        """``(t, x_minus, status)`` for every row of xs (N, n): ``vmap`` of ``flow_to_guard``
        (``lanes`` is for steppers that batch otherwise)."""
        return jax.vmap(lambda x: self.flow_to_guard(system, x, p)[:3])(xs)

    def walk_batch(self, system: HybridSystem, xs, p, visit, memory, max_strides, lanes: int = 1024):
        """Walk every row of xs (N, n) stride after stride, each until ``visit`` stops it.

        After each stride of an item, ``visit(x_plus, status, mem) -> (stop, mem)`` (one
        item; the walk vmaps it) sees the stride's end, x_plus = Δ(x⁻) where it struck and
        NaN where it did not, and updates the item's memory; the item walks on from x_plus
        until ``stop``, a failed stride or ``max_strides`` strides. ``memory``: the items'
        memories at the start, a pytree of (N, ...) arrays. Returns the memories at the end.

        The default walks the batch a stride at a time (``walk_by_strides``), any number of
        domains; ``LeanDOP853`` walks each item in a lane of its own and refills the lane
        with the next item as soon as one stops. Either way an item's result does not
        depend on the others.
        """
        return walk_by_strides(system, self, xs, p, visit, memory, max_strides, lanes)

    @property
    def solver_name(self) -> str:
        """The name written into results (a basin store's fingerprint): the stepper's class."""
        return type(self).__name__

    def settings(self) -> dict:
        """The settings as plain JSON values: solver name, tolerances, time limit, step budget."""
        return {"solver": self.solver_name, "rtol": float(self.rtol), "atol": float(self.atol),
                "t_max": float(self.t_max), "max_steps": int(self.max_steps)}


def check_integrator(integ, who: str) -> AbstractIntegrator:
    """``integ``, or the default ``Integrator()`` for None; anything else is a UsageError."""
    if integ is None:
        return Integrator()
    if not isinstance(integ, AbstractIntegrator):
        raise UsageError(f"{who}: integrator must be an Integrator or LeanDOP853, got {type(integ).__name__}",
                         "e.g. integrator=gc.Integrator(rtol=1e-10)")
    return integ


class Integrator(AbstractIntegrator):
    """How strides are integrated: a diffrax solver, tolerances, time limit and step budget.

    Defaults give about 1e-11 error in the strike state for the simplest walker.
    ``solver``: a diffrax solver; None, the default, is ``diffrax.Dopri8()``, built where a
    stride is traced (``solver_of``), so that making an ``Integrator`` imports nothing and a
    process whose kernels are on disk never imports diffrax.
    """

    solver: diffrax.AbstractSolver | None = eqx.field(static=True, default=None)
    rtol: float = 1e-10
    atol: float = 1e-12
    t_max: float = 20.0
    max_steps: int = eqx.field(static=True, default=4096)

    @property
    def solver_name(self) -> str:
        return "Dopri8" if self.solver is None else type(self.solver).__name__

    def flow_to_guard(self, system: HybridSystem, x0, p, dense: int = 0):
        """The diffrax stepper with grazing-aware events (``_stride_loop``); see :func:`flow_to_guard`."""
        check_dense(dense, "Integrator")
        x0 = jnp.asarray(x0, dtype=jnp.result_type(float))
        leaves, rebuild = flat((self, p, x0))

        def run(*args, prime=None):
            integ, p_, x0_ = rebuild(args)
            return _stride_loop(system, integ, x0_, p_, prime)

        t, x, status, phase, starts = primed_jvp(run, leaves, lambda live: _TAKE_TANGENT)
        samples = _samples(system, self, x0, p, t, x, phase, starts, dense) if dense else None
        return t, x, status, samples


# the carries of ``_stride_loop`` that take a tangent in its jvp (``tangents.primed_jvp``): the
# state, time and the solver's state (its first stage); the controller's are under stop_gradient
_TAKE_TANGENT = ("sstate", "t", "x")


def _stride_loop(system: HybridSystem, integ: Integrator, x0, p, prime=None):
    """Flow from (0, x0) to the armed guard or a fall, stepping diffrax's solver ourselves.

    One loop over all phases. Each accepted step is examined for crossings on the solver's
    dense interpolant by the rule of ``hybrid.crossing`` (a dip through the surface and back
    within a step counts; the first crossing in time is the event), the phase's surface
    screened from its end values and slopes, the fall surface watched at the step's ends.
    diffrax's ``Event`` sees the sign only at step ends, hence this loop. Step sizes come
    from diffrax's PID controller, under ``stop_gradient``; the event time carries the
    implicit-function derivatives (``crossing.event_time``), so jacfwd through a stride, and
    jacfwd of it, is exact for the frozen steps. ``prime`` (optional) maps the initial carry to
    the loop's (``tangents.primed_jvp``).
    Returns (t, x, status, phase, phase_starts).
    """
    import diffrax

    from .crossing import event_time, first_crossing, screen

    sg = jax.lax.stop_gradient
    term = diffrax.ODETerm(lambda t, x, args: system.flow(x, args))
    solver = solver_of(integ)
    if getattr(solver, "scan_kind", "lax") is None:  # its default stage loop is reverse-mode only
        solver = eqx.tree_at(lambda s: s.scan_kind, solver, "lax", is_leaf=lambda v: v is None)
    ctrl = diffrax.PIDController(rtol=integ.rtol, atol=integ.atol)
    phases = system.guard.phases
    n_ph = len(phases)
    fall = system.fall
    dt = x0.dtype
    order = solver.error_order(term)
    t0 = jnp.zeros((), dt)
    # the first step is 0.01, as diffeqsolve takes it (its wrapped terms skip the controller's
    # starting-step heuristic): the step sequence, and so the error, of the former Event path
    t_first, cstate0 = ctrl.init(term, t0, integ.t_max, sg(x0), _DT0, sg(p), solver.func, order)

    def signed_phase(y, k):
        vals = [(1.0 if c.direction == UP else -1.0) * jnp.asarray(c.surface(y, p), dt) for c in phases]
        out = vals[0]
        for j in range(1, n_ph):
            out = jnp.where(k == j, vals[j], out)
        return out

    def surfaces(y, k):
        v = signed_phase(y, k)
        return jnp.stack([v, jnp.asarray(fall(y, p), dt)]) if fall is not None else v[None]

    carry = dict(
        t=t0,
        x=x0,
        dt=sg(jnp.asarray(t_first, dt) - t0),
        cstate=cstate0,
        sstate=solver.init(term, t0, t_first, x0, p),
        jump=jnp.asarray(False),
        phase=jnp.asarray(0, jnp.int32),
        status=jnp.asarray(_RUNNING, jnp.int32),
        steps=_first_step_count(x0, integ),
        starts=jnp.zeros((n_ph,), dt),
    )

    def body(c):
        t, x, k = c["t"], c["x"], c["phase"]
        h = sg(jnp.minimum(c["dt"], integ.t_max - sg(t)))
        t1 = t + h
        y1, y_err, info, sstate, s_res = solver.step(term, t, t1, x, p, c["sstate"], c["jump"])
        y_err = jnp.where(jnp.isfinite(y_err), y_err, jnp.inf)
        keep, n0, n1, _, cstate, c_res = ctrl.adapt_step_size(
            sg(t), sg(t1), sg(x), sg(y1), sg(p), sg(y_err), order, c["cstate"]
        )
        finite = jnp.all(jnp.isfinite(sg(y1)))
        keep = keep & finite
        dt_next = sg(n1 - n0)
        # the step's interpolant, without tangents for the search, with them for the event
        ts, hs = sg(t), h
        interp_s = solver.interpolation_cls(t0=ts, t1=ts + hs, **sg(info))
        interp = solver.interpolation_cls(t0=t, t1=t1, **info)

        def at(a):
            return interp_s.evaluate(ts + a * hs)

        def ends(a):
            return jax.jvp(lambda b: surfaces(at(b), k), (a,), (jnp.ones_like(a),))

        u0, d0 = ends(jnp.zeros((), dt))
        u1, d1 = ends(jnp.ones((), dt))
        live_p = keep & (((u0[0] <= 0) & (u1[0] > 0)) | screen(u0[0], d0[0], u1[0], d1[0]))
        live = jnp.stack([live_p, keep & (u0[1] <= 0) & (u1[1] > 0)]) if fall is not None else live_p[None]

        def u(a, _):
            return jnp.stack([surfaces(at(a[i]), k)[i] for i in range(a.shape[0])])

        found, th_r, _ = first_crossing(u, u0, d0, u1, d1, live)
        if fall is not None:
            fell = found[1] & (~found[0] | (th_r[1] <= th_r[0]))
            th_r = jnp.where(fell, th_r[1], th_r[0])
        else:
            fell, th_r = jnp.asarray(False), th_r[0]
        hit = found[0] & ~fell
        event = hit | fell

        def value(y):
            v = signed_phase(y, k)
            return jnp.where(fell, jnp.asarray(fall(y, p), dt), v) if fall is not None else v

        th = event_time(lambda a: value(interp.evaluate(t + a * hs)), th_r)  # its implicit derivatives
        t_ev, x_ev = t + th * hs, interp.evaluate(t + th * hs)
        last = k == n_ph - 1
        t_new = jnp.where(event, t_ev, jnp.where(keep, t1, t))
        x_new = jnp.where(event, x_ev, jnp.where(keep, y1, x))
        at_end = keep & ~event & (sg(t1) >= integ.t_max * (1.0 - 1e-15))
        steps = c["steps"] + 1
        ok = (s_res == diffrax.RESULTS.successful) & (c_res == diffrax.RESULTS.successful)
        tiny = ~keep & (dt_next <= 1e-14 * jnp.maximum(1.0, jnp.abs(ts)))
        status = jnp.where(
            fell,
            StrideStatus.FELL,
            jnp.where(
                hit & last,
                StrideStatus.STRIKE,
                jnp.where(
                    at_end,
                    StrideStatus.NO_STRIKE,
                    jnp.where(~ok | tiny | (steps >= integ.max_steps), StrideStatus.SOLVER_FAILED, _RUNNING),
                ),
            ),
        )
        nxt = jnp.where(hit & ~last, k + 1, k).astype(jnp.int32)
        return dict(
            t=t_new,
            x=x_new,
            # a phase starts afresh, as its own diffeqsolve did: first step 0.01, fresh controller
            dt=jnp.where(event, _DT0, dt_next),
            cstate=jax.tree.map(lambda a, b: jnp.where(event, a, b), cstate0, cstate),
            sstate=jax.tree.map(lambda a, b: jnp.where(keep & ~event, a, b), sstate, c["sstate"]),
            jump=event | (c["jump"] & ~keep),  # after an event the solver re-evaluates its first stage
            phase=nxt,
            status=status.astype(jnp.int32),
            steps=steps,
            starts=jnp.where((jnp.arange(n_ph) == nxt) & (nxt != k), sg(t_new), c["starts"]),
        )

    c = jax.lax.while_loop(lambda c: c["status"] == _RUNNING, body, carry if prime is None else prime(carry))
    return c["t"], c["x"], c["status"], c["phase"], c["starts"]


def _samples(system, integ, x0, p, t, x_end, phase, starts, n):
    """n equally spaced points of each phase, from a diffrax solve over the phase (no events)."""
    import diffrax

    n_ph = len(system.guard.phases)
    term = diffrax.ODETerm(lambda s, y, args: system.flow(y, args))
    ends = jnp.where(jnp.arange(n_ph) < phase, jnp.concatenate([starts[1:], starts[-1:]]), jax.lax.stop_gradient(t))
    begin = jnp.where(jnp.arange(n_ph) <= phase, starts, jax.lax.stop_gradient(t))
    all_ts, all_xs = [], []
    y = x0
    for j in range(n_ph):
        t_stop = jnp.maximum(ends[j], begin[j] + 1e-9)
        # clipped: begin + (end - begin) * 1.0 can round one ulp past the end, and diffrax then
        # returns inf for every sample of the phase
        ts = jnp.clip(begin[j] + (ends[j] - begin[j]) * jnp.linspace(0.0, 1.0, n), begin[j], t_stop)
        sol = diffrax.diffeqsolve(
            term, solver_of(integ), begin[j], t_stop, None, y, args=p,
            saveat=diffrax.SaveAt(ts=ts), stepsize_controller=diffrax.PIDController(rtol=integ.rtol, atol=integ.atol),
            max_steps=integ.max_steps, throw=False,
        )
        all_ts.append(ts)
        all_xs.append(sol.ys)
        y = jnp.where(j < phase, sol.ys[-1], x_end)
    return jnp.stack(all_ts), jnp.stack(all_xs), jnp.arange(n_ph) <= phase


def _entered_fallen(d, x, p):
    """Whether domain d starts fallen at x: its fall predicate positive and not decreasing (on the
    fallen side and not on its way back), or positive beyond rounding, 1e-9 (1 + ‖x‖∞). A walker
    that starts on its fall surface (the rimless wheel starts where rolling back would end it) sits
    at zero up to rounding, moving to the upright side, and is not fallen."""
    x = jax.lax.stop_gradient(x)
    f0, df0 = jax.jvp(lambda y: jnp.asarray(d.fall(y, p), x.dtype), (x,), (d.flow(x, p),))
    return (f0 > 0) & ((df0 >= 0) | (f0 > 1e-9 * (1.0 + jnp.max(jnp.abs(x)))))


def fell_on_entry(d, x, p, t, x_minus, status, *, batch: bool = False):
    """A domain's flow ``(t, x_minus, status)`` from x, with the rule for a domain entered already
    fallen applied (its fall surface is never crossed upward, so the integrator does not see it):
    such a domain ends at once, at x, with status FELL and time 0. Returns those three and the
    ``fallen`` flag. Used by every loop over domains (``around``, ``maps.simulate``)."""
    if d.fall is None:
        return t, x_minus, status, jnp.zeros(jnp.shape(status), bool)
    fallen = jax.vmap(lambda y: _entered_fallen(d, y, p))(x) if batch else _entered_fallen(d, x, p)
    col = fallen[:, None] if batch else fallen
    return (jnp.where(fallen, jnp.zeros_like(t), t), jnp.where(col, x, x_minus),
            jnp.where(fallen, StrideStatus.FELL, status).astype(status.dtype), fallen)


def around(system, x, p, flow, reset, *, batch: bool = False):
    """One pass around the domain cycle: ``flow(d, x) -> (t, x_minus, status)`` to each
    domain's armed guard, then ``reset(d, x_minus)`` into the next domain. A domain entered with
    its fall predicate already positive ends at once with status FELL, time 0 (``fell_on_entry``).
    A stride that fails in domain j enters the later domains with a NaN state, which the
    integrators end at once (status SOLVER_FAILED), and keeps domain j's status and time. With
    ``batch`` the arrays have a leading batch axis. Returns (x_plus, x_minus, time, status,
    domain_times), the fields of ``maps.stride.Stride``; for one domain this is the plain
    stride, x_plus = Δ(x_minus) where it struck, NaN where not."""
    col = (lambda a: a[:, None]) if batch else (lambda a: a)  # noqa: E731
    times = []
    for j, d in enumerate(system.domains):
        t, x_minus, st, _ = fell_on_entry(d, x, p, *flow(d, x), batch=batch)
        if j == 0:
            status, total = st, t
            times.append(t)
        else:  # only where every earlier domain struck (``entered``) does this domain count
            status = jnp.where(entered, st, status)
            total = total + jnp.where(entered, t, 0.0)
            times.append(jnp.where(entered, t, jnp.nan))
        entered = status == StrideStatus.STRIKE  # the first failure is kept in status
        x = jnp.where(col(entered), reset(d, x_minus), jnp.nan)
    return x, x_minus, total, status, jnp.stack(times, axis=-1)


def walk_by_strides(system, integ: AbstractIntegrator, xs, p, visit, memory, max_strides, lanes: int = 1024):
    """``AbstractIntegrator.walk_batch`` a stride at a time: every item in the batch walks
    stride ``i`` (``around``, the integrator's ``flow_to_guard_batch``) before any walks stride
    ``i + 1``; the loop ends when no item walks on. A stopped item's lane walks from a NaN
    state, which the integrators end at its first step."""
    flow = lambda d, ys: integ.flow_to_guard_batch(d, ys, p, lanes)  # noqa: E731
    reset = lambda d, ys: jax.vmap(lambda y: d.jump(y, p))(ys)  # noqa: E731
    visit_all = jax.vmap(visit)

    def body(c):
        i, x, mem, live = c
        x_plus, _, _, status, _ = around(system, jnp.where(live[:, None], x, jnp.nan), p, flow, reset, batch=True)
        stop, new = visit_all(x_plus, status, mem)
        mem = _rows_where(live, new, mem)
        return i + 1, x_plus, mem, live & ~stop & (status == StrideStatus.STRIKE)

    live = jnp.ones((xs.shape[0],), bool)
    c = (jnp.asarray(0, jnp.int32), xs, memory, live)
    return jax.lax.while_loop(lambda c: (c[0] < max_strides) & jnp.any(c[3]), body, c)[2]


def _rows_where(mask, new, old):
    """The pytree ``new`` in the rows (leading axis) where ``mask`` (N,) holds, ``old`` elsewhere."""
    return jax.tree.map(lambda b, a: jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), b, a), new, old)


def flow_to_guard(system: HybridSystem, x0, p, integ: AbstractIntegrator, dense: int = 0):
    """Flow from x0 at t = 0 to the armed guard, with the integrator ``integ``.

    Returns ``(t_strike, x_minus, status, samples)``. With ``dense = n > 0``,
    ``samples = (ts, xs, valid)`` holds n equally spaced points of each phase, with
    shapes (phases, n), (phases, n, dim) and (phases,); ``valid`` is False for the
    phases after a failed one, which start from its end state and mean nothing.
    ``integ.flow_to_guard(system, x0, p, dense)``, for any ``AbstractIntegrator``.
    """
    return check_integrator(integ, "flow_to_guard").flow_to_guard(system, x0, p, dense)


# The default integrator as a kernel's static argument (``disk_jit``): ``Integrator()`` built only
# when the kernel is traced, so a warm process, its kernels on disk, never imports diffrax; its
# tolerances are runtime values, as an explicit Integrator()'s.
DEFAULT_INTEGRATOR = Deferred.module(Integrator)
