"""The stride map P(x; p): from just after one impact to just after the next.

    P(x; p) = Δ(φ_T(x; p), p),   T = first armed zero of h(φ_t(x; p), p)

For a system with several domains (``hybrid.system.MultiDomainSystem``) a stride goes once
around the cycle, each domain flowing to its own armed guard and jumping into the next:

    P = P_{J−1} ∘ … ∘ P_0,   P_j(x) = Δ_j(φ^j_{T_j(x)}(x)),

all intermediate events inside the one traced function, so that ``jit``, ``vmap`` and
``jacfwd`` see every event time and reset. A one-domain ``HybridSystem`` is the case J = 1
and runs the very same code (``hybrid.integrate.around``).

Its Jacobian comes from forward-mode autodiff through the integrator and the event
time; ``saltation_jacobian`` gives the same matrix from the variational equations,

    DP = DP_{J−1} ⋯ DP_0,   DP_j = DΔ_j · (I − f_j h_jₓᵀ / (h_jₓ·f_j)) · Φ_j(T_j),

with f_j and h_jₓ at domain j's pre-event state, as an independent check.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..errors import UsageError
from ..hybrid.integrate import AbstractIntegrator, Integrator, StrideStatus, around, check_integrator, solver_of  # noqa: F401  (Integrator: re-exported)
from ..hybrid.system import SYSTEM_TYPES, HybridSystem, MultiDomainSystem
from .section import Section

__all__ = ["Iterates", "Stride", "flow_map", "iterate", "return_map", "saltation_jacobian", "stride", "stride_batch", "stride_jacobian"]


def _keyword_only(n_fixed: int, *names: str):
    """The parameters after the first ``n_fixed`` are keyword-only (``names``, in their former
    order), with one release of grace: passed by position, the former calling shape, they are
    mapped to their names with a DeprecationWarning. One calling shape per verb."""

    def wrap(fn):
        @functools.wraps(fn)
        def call(*args, **kw):
            extra = args[n_fixed:]
            if len(extra) > len(names):
                raise UsageError(f"{fn.__name__}: too many arguments ({len(args)})",
                                 f"pass {', '.join(n + '=' for n in names)} by keyword")
            if extra:
                import warnings

                given = names[: len(extra)]
                for n in given:
                    if n in kw:
                        raise UsageError(f"{fn.__name__}: {n} given twice", f"pass {n}= once, by keyword")
                warnings.warn(f"{fn.__name__}: pass {', '.join(n + '=' for n in given)} by keyword; by position is "
                              "deprecated", DeprecationWarning, stacklevel=2)
                kw.update(zip(given, extra))
            return fn(*args[:n_fixed], **kw)

        return call

    return wrap


class Stride(eqx.Module):
    """One stride: post-impact state, pre-impact state, strike time and status.

    ``x_minus`` is the last domain's state before its event; ``time`` the whole stride's (to
    the failure, for a stride that fails); ``domain_times`` (J,) the time spent in each of the
    J domains, NaN for the domains a failed stride never entered.
    """

    x_plus: jax.Array
    x_minus: jax.Array
    time: jax.Array
    status: jax.Array
    domain_times: jax.Array


def _states(system, x, ndim: int, who: str):
    """``x`` as a float array of shape (n,) or (N, n); a UsageError names what is wrong (shapes and dtypes only:
    values may be traced). A NaN state is not an error: its stride ends with status SOLVER_FAILED."""
    if not isinstance(system, SYSTEM_TYPES):
        raise UsageError(f"{who}: system must be a HybridSystem or a MultiDomainSystem, got {type(system).__name__}",
                         "pass model.system")
    try:
        dtype = np.dtype(x.dtype) if hasattr(x, "dtype") else np.asarray(x).dtype
    except Exception:  # ragged lists, objects
        dtype = None
    if dtype is None or not (np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer)):
        raise UsageError(f"{who}: states must be real numbers, got {type(x).__name__} of dtype {dtype}",
                         "pass a float array of the model's state")
    x = jnp.asarray(x, dtype=float)
    n = system.dim
    want = "(n,)" if ndim == 1 else "(N, n)"
    if x.ndim != ndim or (n and x.shape[-1] != n):
        names = f" ({', '.join(system.state_names)})" if n else ""
        raise UsageError(f"{who}: states must have shape {want} with n = {n or 'the state dimension'}{names}, got {x.shape}",
                         "pass full post-impact states in the model's coordinates")
    return x


def _params(p, who: str):
    from collections.abc import Mapping

    if not isinstance(p, Mapping):
        raise UsageError(f"{who}: params must be a mapping of names to numbers (model.make_params(...)), got {type(p).__name__}",
                         "build them with model.make_params({...})")
    return p


def _missing_key(e: KeyError, who: str) -> UsageError:
    return UsageError(f"{who}: params has no entry {e.args[0]!r}", "build the params with model.make_params({...}), which fills in the defaults")


@_keyword_only(3, "integrator")
def stride(system: HybridSystem, x, p, *, integrator: AbstractIntegrator | None = None) -> Stride:
    """One stride P(x; p). Works under jit, vmap and jacfwd; never raises on a fall.

    Raises ``UsageError`` for a state of the wrong shape or dtype, or params that are not a
    mapping or lack a key the model reads; a NaN state gives status ``SOLVER_FAILED``.
    """
    integ = check_integrator(integrator, "stride")
    x = _states(system, x, 1, "stride")
    p = _params(p, "stride")
    try:
        if not _traced((x, p)):  # called eagerly: one compiled kernel for every state, parameter and tolerance
            return _single(system, integ, x, p)
        return _stride(system, integ, x, p)
    except KeyError as e:
        raise _missing_key(e, "stride") from None


def _traced(tree) -> bool:
    return any(isinstance(a, jax.core.Tracer) for a in jax.tree.leaves(tree))


def _runtime(p):
    """The parameters as runtime values, even when a caller's ``jit`` closed over them: XLA would
    otherwise fold them into the program as constants and compile different arithmetic (a
    split-domain compass stride moved by 5e-11), so the same inputs would give different bits
    eagerly (``_single``, where they are arguments) and under a caller's ``jit`` or ``vmap``."""
    return jax.lax.optimization_barrier(jax.tree.map(jnp.asarray, p))


def _stride(system, integ, x, p):
    p = _runtime(p)
    return Stride(*around(system, x, p, lambda d, y: integ.flow_to_guard(d, y, p)[:3], lambda d, y: d.jump(y, p)))


# An eager stride runs through this kernel, the state, the parameters and the integrator's
# tolerances as arguments: run op by op, diffrax's loop would be compiled with the parameters
# as constants, again for every new value (2.6-4.1 s per domain for the SLIP runner).
_single = jax.jit(_stride, static_argnums=(0,))


@_keyword_only(3, "integrator", "lanes", "devices")
def stride_batch(system: HybridSystem, xs, p, *, integrator=None, lanes: int = 1024, devices: int | None = 1) -> Stride:
    """P over a batch xs (N, n): a Stride of (N, ...) arrays, values only.

    The integrator's ``flow_to_guard_batch`` runs the batch: with ``LeanDOP853``, ``lanes``
    strides run at a time and a lane takes the next queued state as soon as its stride
    ends, so that a few long strides (falls, slow gaits) do not hold the whole batch; the
    default (``Integrator``) is ``vmap(stride)``. ``devices``: split the batch over that many JAX CPU devices
    (None: all of them; gaitcycle makes one per core, ``_config``), which run at the same
    time, except where the program calls LAPACK (a linear solve in a flow or a reset: the
    compass gait's reset, the kneed walker's and the torso biped's flows): its shards run
    one after the other (``_calls_lapack``; two at once can deadlock). Inside a caller's
    ``jit`` the batch runs as one program on the caller's device.

    Deterministic: with ``LeanDOP853`` a state's result is the same to the last bit in any
    batch, for any ``lanes``, on 1 or 2 devices and in any process (``tests/test_determinism.py``).
    It can differ in the last bits from ``stride`` on that state alone, which XLA compiles
    as another program (see ``_batch``).
    """
    integ = check_integrator(integrator, "stride_batch")
    xs = _states(system, xs, 2, "stride_batch")
    p = _params(p, "stride_batch")
    if xs.shape[0] == 0:
        raise UsageError("stride_batch: no states (shape (0, n))", "pass at least one state")
    if not (isinstance(lanes, int) and not isinstance(lanes, bool) and lanes >= 1):
        raise UsageError(f"stride_batch: lanes must be a positive int, got {lanes!r}", "e.g. lanes=1024")
    avail = jax.devices("cpu")
    k = len(avail) if devices is None else devices
    if not (isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= len(avail)):
        raise UsageError(f"stride_batch: devices must be None or an int in 1..{len(avail)} (the CPU devices), got {devices!r}")
    k = min(k, xs.shape[0])
    if k > 1 and any(isinstance(a, jax.core.Tracer) for a in jax.tree.leaves((xs, p))):
        k = 1  # inside a caller's jit: one program, on the caller's device
    try:
        if k == 1:
            return _batch(system, integ, lanes, xs, p)
        # One program per device, each exactly the one-device program on its shard,
        # dispatched asynchronously so that the shards run at the same time, unless the
        # program calls LAPACK (``_calls_lapack``): then one after the other.
        N, devs = xs.shape[0], jax.devices("cpu")[:k]
        pad = -N % k  # equal shards: repeat the last state, drop its copies after
        xp = jnp.concatenate([xs, jnp.repeat(xs[-1:], pad, axis=0)]) if pad else jnp.asarray(xs)
        shards = jnp.split(xp, k)
        one_at_a_time = _calls_lapack(system, integ, lanes, shards[0], p)
        outs = []
        for x, d in zip(shards, devs):
            outs.append(_batch(system, integ, lanes, jax.device_put(x, d), jax.device_put(p, d)))
            if one_at_a_time:
                jax.block_until_ready(outs[-1])
    except KeyError as e:
        raise _missing_key(e, "stride_batch") from None
    out = jax.tree.map(lambda *a: jnp.concatenate([jax.device_put(v, devs[0]) for v in a]), *outs)
    return jax.tree.map(lambda a: a[:N], out) if pad else out


# jax's CPU linear algebra (jaxlib's LAPACK kernels: LU, triangular solves, Cholesky, QR,
# eigen- and singular values) splits a large enough batch of matrices over XLA's intra-op
# thread pool and waits, on the pool thread that runs it, for the pieces. Two device programs
# inside such a kernel at once, on a pool of two threads (two cores), wait for each other for
# ever: 20000 compass strides on two devices (its reset solves a 6x6 system for every state)
# deadlocked in 4 runs of 4 with the stages unrolled. (A shard_map over the devices, the
# first way this was built, "deadlocked in XLA's CPU runtime" on 2000 compass states: the
# same wait.) Such programs run their shards one after the other.
_LAPACK_PRIMITIVES = frozenset({"lu", "triangular_solve", "cholesky", "eigh", "eig", "svd", "qr", "geqrf", "geqp3",
                                "householder_product", "schur", "hessenberg", "tridiagonal", "tridiagonal_solve"})
_lapack_calls: dict = {}


def _calls_lapack(system, integ, lanes, x, p) -> bool:
    """Whether the one-device batch program for states shaped like ``x`` calls a LAPACK
    kernel (a primitive of ``_LAPACK_PRIMITIVES`` anywhere in its jaxpr), once per program:
    keyed as ``_batch`` compiles, on the static arguments and the shapes of the others (an
    integrator's tolerances are runtime values, so a new tolerance is the same program)."""
    leaves, tree = jax.tree.flatten((integ, x, p))
    key = (system, lanes, tree, tuple((np.shape(v), str(np.result_type(v))) for v in leaves))
    if key not in _lapack_calls:
        _lapack_calls[key] = _has_primitive(_batch.trace(system, integ, lanes, x, p).jaxpr.jaxpr, _LAPACK_PRIMITIVES)
    return _lapack_calls[key]


def _has_primitive(jaxpr, names) -> bool:
    """Whether a primitive of ``names`` is in ``jaxpr`` or any jaxpr nested in it."""
    from jax.extend.core import subjaxprs

    return any(e.primitive.name in names for e in jaxpr.eqns) or any(_has_primitive(j, names) for j in subjaxprs(jaxpr))


@functools.partial(jax.jit, static_argnums=(0, 2))
def _batch(system, integ, lanes, xs, p):
    # Same inputs, same bits. One compiled program per (N, lanes) whether or not the
    # caller jits, with the parameters and the integrator's tolerances always traced: XLA
    # folds constants at compile time (captured parameters would be folded, arguments not),
    # and where XLA's CPU code may use FMA instructions (gaitcycle._config builds it for AVX,
    # which has none, on x86-64) LLVM contracts a*b + c inside a fusion, so two programs that
    # fuse differently, or a vectorized loop and its scalar remainder, round differently. Every lane runs the same vmapped loop body (lanes only widen it),
    # and the lean stepper has no reduction whose order depends on the batch's shape (for
    # states of up to 32 components; its looped stages, for large vector fields, do a dot per
    # stage, and a model's own reductions are the model's), so a state's bits do not depend
    # on N, lanes or the device (measured on the simplest walker and the compass gait). A lone
    # ``stride`` differs: its loop has real conditionals (under vmap both branches run and are
    # selected), so its fusions, and with them the last bits, are its own. The barrier keeps a
    # caller's jit with captured (constant) states or parameters from folding them into the loop.
    xs, p = jax.lax.optimization_barrier((xs, p))
    return _stride_batch(system, xs, p, integ, lanes)


def _stride_batch(system, xs, p, integ: AbstractIntegrator, lanes):
    # domain by domain, each a refilled batch of its own (a lane whose stride failed in an
    # earlier domain enters with a NaN state and ends at its first step)
    return Stride(*around(system, xs, p, lambda d, ys: integ.flow_to_guard_batch(d, ys, p, lanes),
                          lambda d, ys: jax.vmap(lambda y: d.jump(y, p))(ys), batch=True))


@_keyword_only(4, "k", "integrator")
def return_map(system: HybridSystem, section: Section, z, p, *, k: int = 1, integrator=None):
    """The k-stride map in section coordinates, z ↦ c(Pᵏ(ℓ(z))).

    Returns ``(z_next, x_next, step_times, status)``, status being the first failure
    among the k strides (STRIKE if none).
    """
    x = section.lift(jnp.asarray(z, dtype=float), p)
    it = iterate(system, x, p, k=k, integrator=integrator)
    return section.chart(it.x, p), it.x, it.times, it.status


class Iterates(eqx.Module):
    """k strides from x₀: ``x`` = x_k, ``status`` the first failure (STRIKE if none),
    ``fell_at`` its 0-based stride index (−1, the array sentinel, if none), ``states``
    (kmax, n) the post-impact states x₀ … x_{k−1} and ``times`` (kmax,) the step times,
    NaN beyond k, and ``domain_times`` (kmax, J) the time of each stride in each of its J domains. After a failure the state is NaN (a failed stride has no x⁺) and
    ``status`` and ``fell_at`` keep the first failure."""

    x: jax.Array
    status: jax.Array
    fell_at: jax.Array
    states: jax.Array
    times: jax.Array
    domain_times: jax.Array


def iterate(system: HybridSystem, x, p, *, k, integrator=None, kmax: int | None = None) -> Iterates:
    """The k-stride loop x_{i+1} = P(x_i; p), i = 0 … k−1: the one implementation of it.

    ``k``: a Python int, or a traced integer (then ``kmax``, the size of the per-stride
    buffers, is required: one compilation serves every k ≤ kmax, as in continuation).
    Strides after the first failure still run, from its NaN state, and change nothing.
    Works under jit, vmap and jacfwd.
    """
    integ = check_integrator(integrator, "iterate")
    if kmax is None:
        if not (isinstance(k, int) and not isinstance(k, bool)):
            raise UsageError(f"iterate: a traced k needs kmax, the size of the per-stride buffers, got k={k!r}", "pass kmax=")
        kmax = k
    if not (isinstance(kmax, int) and not isinstance(kmax, bool) and kmax >= 1):
        raise UsageError(f"iterate: kmax must be an int >= 1, got {kmax!r}", "e.g. kmax=8")
    if isinstance(k, int) and not _traced((x, p)):  # called eagerly: one kernel for every state and value
        return _iterate_kernel(system, integ, k, kmax, jnp.asarray(x), p)
    return _iterate_body(system, integ, k, kmax, x, p)


def _iterate_body(system, integ, k, kmax, x, p):
    p = _runtime(p)
    x = jnp.asarray(x)
    n = x.shape[0]
    states0 = jnp.full((kmax, n), jnp.nan, x.dtype).at[0].set(x)
    times0 = jnp.full((kmax,), jnp.nan, x.dtype)
    dtimes0 = jnp.full((kmax, len(system.domains)), jnp.nan, x.dtype)

    def body(i, c):
        x, status, fell_at, states, times, dtimes = c
        s = stride(system, x, p, integrator=integ)
        ok = status == StrideStatus.STRIKE
        fell_at = jnp.where(ok & (s.status != StrideStatus.STRIKE), i, fell_at).astype(jnp.int32)
        status = jnp.where(ok, s.status, status)
        x_next = jnp.where(ok, s.x_plus, x)
        times = times.at[i].set(s.time)
        dtimes = dtimes.at[i].set(s.domain_times)
        j = jnp.minimum(i + 1, kmax - 1)
        states = states.at[j].set(jnp.where(i + 1 < k, x_next, states[j]))
        return x_next, status, fell_at, states, times, dtimes

    init = (x, jnp.asarray(StrideStatus.STRIKE, dtype=jnp.int32), jnp.asarray(-1, jnp.int32), states0, times0, dtimes0)
    return Iterates(*jax.lax.fori_loop(0, k, body, init))


_iterate_kernel = jax.jit(_iterate_body, static_argnums=(0, 2, 3))


def _iterate(system, x, p, k, integrator):
    """Deprecated alias of ``iterate``, with its former return value (x_k, times, status)."""
    it = iterate(system, x, p, k=k, integrator=integrator)
    return it.x, it.times, it.status


@_keyword_only(3, "integrator", "k")
def stride_jacobian(system: HybridSystem, x, p, *, integrator=None, k: int = 1):
    """(Pᵏ(x), DPᵏ(x)) with DP from jacfwd through the integrator and the event time."""

    integ = check_integrator(integrator, "stride_jacobian")
    x = jnp.asarray(x, dtype=float)
    if isinstance(k, int) and not _traced((x, p)):  # called eagerly: one kernel for every state and value
        return _jacobian_kernel(system, integ, k, x, p)
    return _jacobian(system, integ, k, x, p)


def _jacobian(system, integ, k, x, p):
    def f(x):
        x_end = iterate(system, x, p, k=k, integrator=integ).x
        return x_end, x_end

    jac, value = jax.jacfwd(f, has_aux=True)(x)
    return value, jac


_jacobian_kernel = jax.jit(_jacobian, static_argnums=(0, 2))


@_keyword_only(4, "integrator")
def flow_map(system: HybridSystem, x, p, t, *, integrator=None):
    """φ_t(x; p) for a fixed time t, with no events (for state-transition matrices). ``system``: a
    ``HybridSystem`` or one ``Domain`` (a ``MultiDomainSystem`` has a flow per domain: pass one
    of its ``domains``). Called eagerly, one compiled kernel serves every state, parameter value,
    time and tolerance (``_flow_map_kernel``)."""
    if isinstance(system, MultiDomainSystem):
        raise UsageError("flow_map: a MultiDomainSystem has one flow per domain", "pass one of system.domains")
    integ = check_integrator(integrator, "flow_map")
    x = jnp.asarray(x, dtype=float)
    if not _traced((x, p, t)):  # called eagerly: op by op, diffrax compiled its solve again for every call
        return _flow_map_kernel(system, integ, x, p, jnp.asarray(t, dtype=float))
    return _flow_map(system, integ, x, p, t)


def _flow_map(system, integ, x, p, t):
    import diffrax

    term = diffrax.ODETerm(lambda s, y, args: system.flow(y, args))
    sol = diffrax.diffeqsolve(
        term,
        solver_of(integ),
        0.0,
        t,
        None,
        x,
        args=p,
        stepsize_controller=diffrax.PIDController(rtol=integ.rtol, atol=integ.atol),
        max_steps=integ.max_steps,
        adjoint=diffrax.ForwardMode(),
    )
    return sol.ys[-1]


_flow_map_kernel = jax.jit(_flow_map, static_argnums=(0,))


@_keyword_only(3, "integrator")
def saltation_jacobian(system: HybridSystem, x, p, *, integrator=None):
    """DP from the variational equations Φ̇ = Df Φ and the saltation matrices (no AD through events).

    For each domain j in turn: its event time T_j comes from an ordinary flow to its guard;
    Φ_j(T_j) is integrated with the state as the augmented ODE (x, Φ), and the factor
    DΔ_j (I − f_j h_jₓᵀ / (h_jₓ·f_j)) is applied at domain j's pre-event state. DP is the
    product of these per-domain Jacobians, the last domain's on the left. Called eagerly, one
    compiled kernel serves every state, parameter value and tolerance (``_saltation_kernel``).
    """
    integ = check_integrator(integrator, "saltation_jacobian")
    x = _states(system, x, 1, "saltation_jacobian")
    p = _params(p, "saltation_jacobian")
    try:
        if not _traced((x, p)):  # called eagerly: op by op, every call compiled its loops again (0.7-1.6 s)
            return _saltation_kernel(system, integ, x, p)
        return _saltation(system, integ, x, p)
    except KeyError as e:
        raise _missing_key(e, "saltation_jacobian") from None


def _saltation(system, integ, x, p):
    J = None
    for d in system.domains:
        Jd, x = _domain_saltation(d, x, p, integ)
        J = Jd if J is None else Jd @ J
    return J


_saltation_kernel = jax.jit(_saltation, static_argnums=(0,))


def _domain_saltation(d, x, p, integ):
    """(DP_j, P_j(x)) of one domain's map P_j = Δ_j ∘ φ^j_{T_j}, from the variational equations."""
    import diffrax

    n = x.shape[0]
    t_event = jax.lax.stop_gradient(integ.flow_to_guard(d, x, p)[0])

    def aug(t, y, args):
        xs, Phi = y
        fx, jvp = jax.linearize(lambda z: d.flow(z, args), xs)
        return fx, jax.vmap(jvp, in_axes=1, out_axes=1)(Phi)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(aug),
        solver_of(integ),
        0.0,
        t_event,
        None,
        (x, jnp.eye(n)),
        args=p,
        stepsize_controller=diffrax.PIDController(rtol=integ.rtol, atol=integ.atol),
        max_steps=integ.max_steps,
    )
    x_minus, Phi = sol.ys[0][-1], sol.ys[1][-1]
    f_minus = d.flow(x_minus, p)
    h_x = jax.grad(lambda z: d.guard.surface(z, p))(x_minus)
    salt = jnp.eye(n) - jnp.outer(f_minus, h_x) / jnp.dot(h_x, f_minus)
    D_reset = jax.jacfwd(lambda z: d.jump(z, p))(x_minus)
    return D_reset @ salt @ Phi, d.jump(x_minus, p)
