"""A lean DOP853 stepper for strides: one compiled loop per stride, events on the dense output.

    >>> import jax.numpy as jnp, gaitcycle as gc
    >>> from gaitcycle.hybrid.lean import LeanDOP853
    >>> m = gc.models.simplest
    >>> p = m.make_params({"slope": 0.009})
    >>> x0 = m.section.lift(jnp.array([0.2003109005, -0.1998324730]), p)
    >>> s = gc.stride(m.system, x0, p, LeanDOP853())
    >>> print(int(s.status), round(float(s.time), 6))
    0 3.882464

Method (Hairer, Norsett & Wanner, *Solving ODEs I*, II.5 and II.10; coefficients of
Hairer's ``dop853.f``, as in scipy):

- **Steps.** Dormand-Prince 8(5,3), 12 stages. Local error in the scaled RMS norm,
  sc = atol + rtol max(|y0|, |y1|), e5 = h sum E5_j K_j / sc, e3 = h sum E3_j K_j / sc:
  err = |e5|^2 / sqrt(n (|e5|^2 + 0.01 |e3|^2)); accepted when err <= 1.
- **Controller.** PI (Hairer's stabilised controller), h_new = h clip(0.9 err^-(1/8 - 0.2 b)
  err_prev^b, 0.2, 10) with b = 0.04, no growth right after a rejection. Step sizes and
  decisions are under ``stop_gradient``: jacfwd differentiates the discrete map with
  the step sequence frozen.
- **One loop per stride.** The carry holds the phase index (the arming crossings, then
  the guard, as in ``hybrid.system``); the fall surface (UP) is watched in every phase.
- **Events on the dense output, grazing-aware** (the rule of ``hybrid.crossing``: the
  first passage from <= 0 to > 0 inside the step, not only a sign change between its ends).
  Each accepted step screens the phase's surface from its end values and slopes (K[11],
  the stage at c = 1, standing in for f(y1)); a step the screen flags, or whose ends show
  a fall, spends one more iteration on the three extra stages of the degree-7 dense output
  X(theta), using the slots of the ordinary stages (so under vmap no lane pays for them on
  ordinary steps), and locates theta* on s(X(theta)) -- a polynomial, no vector-field
  evaluations: the extremum by Newton on ds/dtheta where its sign decides, the root by
  safeguarded Newton started at the cubic Hermite's root. The step is truncated at
  theta*; the next phase starts there.
- **Batches.** ``flow_to_guard_batch`` (``gc.stride_batch``) runs a fixed number of lanes
  and starts the next queued state in a lane as soon as its stride ends, so that the loop
  runs about N mean(steps) / lanes iterations, not max(steps) for all N as under vmap.
- **Derivative of the event time.** theta* carries the implicit-function tangent
  d theta* = -(s_x . dX + s_p . dp) / (s_x . X'(theta*)), i.e. dt* = -(h_x . dx)/(h_x . f) on the
  interpolant; the state at the event carries dX + X' d theta*. ``crossing.event_time``
  attaches it as a rule that differentiates again, so second derivatives are exact too.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .crossing import _root, event_time, first_crossing, screen  # noqa: F401  (_root: tests use it from here)
from ..errors import UsageError
from .integrate import AbstractIntegrator, StrideStatus, _first_step_count, _rows_where, check_dense, fell_on_entry
from .system import UP, HybridSystem
from .tangents import flat, primed_jvp

__all__ = ["LeanDOP853"]

_C = (0.0, 0.05260015195876773, 0.0789002279381516, 0.1183503419072274, 0.2816496580927726, 0.3333333333333333, 0.25, 0.3076923076923077, 0.6512820512820513, 0.6, 0.8571428571428571, 1.0, 1.0, 0.1, 0.2, 0.7777777777777778)
_A = {  # row i: stage i+1 = f(x + h sum_j a_ij K_j); row 12 is the solution (b_j), rows 13-15 the dense stages
    1: ((0, 0.05260015195876773),),
    2: ((0, 0.0197250569845379), (1, 0.0591751709536137)),
    3: ((0, 0.02958758547680685), (2, 0.08876275643042054)),
    4: ((0, 0.2413651341592667), (2, -0.8845494793282861), (3, 0.924834003261792)),
    5: ((0, 0.037037037037037035), (3, 0.17082860872947386), (4, 0.12546768756682242)),
    6: ((0, 0.037109375), (3, 0.17025221101954405), (4, 0.06021653898045596), (5, -0.017578125)),
    7: ((0, 0.03709200011850479), (3, 0.17038392571223998), (4, 0.10726203044637328), (5, -0.015319437748624402), (6, 0.008273789163814023)),
    8: ((0, 0.6241109587160757), (3, -3.3608926294469414), (4, -0.868219346841726), (5, 27.59209969944671), (6, 20.154067550477894), (7, -43.48988418106996)),
    9: ((0, 0.47766253643826434), (3, -2.4881146199716677), (4, -0.590290826836843), (5, 21.230051448181193), (6, 15.279233632882423), (7, -33.28821096898486), (8, -0.020331201708508627)),
    10: ((0, -0.9371424300859873), (3, 5.186372428844064), (4, 1.0914373489967295), (5, -8.149787010746927), (6, -18.52006565999696), (7, 22.739487099350505), (8, 2.4936055526796523), (9, -3.0467644718982196)),
    11: ((0, 2.273310147516538), (3, -10.53449546673725), (4, -2.0008720582248625), (5, -17.9589318631188), (6, 27.94888452941996), (7, -2.8589982771350235), (8, -8.87285693353063), (9, 12.360567175794303), (10, 0.6433927460157636)),
    12: ((0, 0.054293734116568765), (5, 4.450312892752409), (6, 1.8915178993145003), (7, -5.801203960010585), (8, 0.3111643669578199), (9, -0.1521609496625161), (10, 0.20136540080403034), (11, 0.04471061572777259)),
    13: ((0, 0.056167502283047954), (6, 0.25350021021662483), (7, -0.2462390374708025), (8, -0.12419142326381637), (9, 0.15329179827876568), (10, 0.00820105229563469), (11, 0.007567897660545699), (12, -0.008298)),
    14: ((0, 0.03183464816350214), (5, 0.028300909672366776), (6, 0.053541988307438566), (7, -0.05492374857139099), (10, -0.00010834732869724932), (11, 0.0003825710908356584), (12, -0.00034046500868740456), (13, 0.1413124436746325)),
    15: ((0, -0.42889630158379194), (5, -4.697621415361164), (6, 7.683421196062599), (7, 4.06898981839711), (8, 0.3567271874552811), (12, -0.0013990241651590145), (13, 2.9475147891527724), (14, -9.15095847217987)),
}
_E3 = ((0, -0.18980075407240762), (5, 4.450312892752409), (6, 1.8915178993145003), (7, -5.801203960010585), (8, -0.4226823213237919), (9, -0.1521609496625161), (10, 0.20136540080403034), (11, 0.02265179219836082))
_E5 = ((0, 0.01312004499419488), (5, -1.2251564463762044), (6, -0.4957589496572502), (7, 1.6643771824549864), (8, -0.35032884874997366), (9, 0.3341791187130175), (10, 0.08192320648511571), (11, -0.022355307863886294))
_D = (
    ((0, -8.428938276109013), (5, 0.5667149535193777), (6, -3.0689499459498917), (7, 2.38466765651207), (8, 2.117034582445028), (9, -0.871391583777973), (10, 2.2404374302607883), (11, 0.6315787787694688), (12, -0.08899033645133331), (13, 18.148505520854727), (14, -9.194632392478356), (15, -4.436036387594894)),
    ((0, 10.427508642579134), (5, 242.28349177525817), (6, 165.20045171727028), (7, -374.5467547226902), (8, -22.113666853125306), (9, 7.733432668472264), (10, -30.674084731089398), (11, -9.332130526430229), (12, 15.697238121770845), (13, -31.139403219565178), (14, -9.35292435884448), (15, 35.81684148639408)),
    ((0, 19.985053242002433), (5, -387.0373087493518), (6, -189.17813819516758), (7, 527.8081592054236), (8, -11.57390253995963), (9, 6.8812326946963), (10, -1.0006050966910838), (11, 0.7777137798053443), (12, -2.778205752353508), (13, -60.19669523126412), (14, 84.32040550667716), (15, 11.99229113618279)),
    ((0, -25.69393346270375), (5, -154.18974869023643), (6, -231.5293791760455), (7, 357.6391179106141), (8, 93.40532418362432), (9, -37.45832313645163), (10, 104.0996495089623), (11, 29.8402934266605), (12, -43.53345659001114), (13, 96.32455395918828), (14, -39.17726167561544), (15, -149.72683625798564)),
)

_SAFETY, _MIN_FACTOR, _MAX_FACTOR, _BETA = 0.9, 0.2, 10.0, 0.04
_EXPO = 1.0 / 8.0 - 0.2 * _BETA  # PI exponents of Hairer's dop853 (beta = 0.04)
_RUNNING = -1
# Vector fields up to this many jaxpr equations (counted as a stride traces them, parameters
# traced: reading them adds equations) get their 12 stages unrolled; larger ones (the kneed
# walker's 738, the torso biped's 1599) are looped, for compile time. At 60 the compass gait's
# field (47 equations with concrete parameters, 82 as a stride traces it) was looped: its
# stride cost 279 µs against 61 µs unrolled, its Jacobian 740 against 157 µs, a batch 32.5
# against 19.2 µs per stride, with the same compile time and the same bits. (Unrolled, 20000
# compass strides on two devices deadlocked in jaxlib's batched LU: ``maps.stride._calls_lapack``.)
_UNROLL_EQNS = 200
_sg = lax.stop_gradient


def _dense_tableau():
    A = [[0.0] * 16 for _ in range(16)]
    for i, row in _A.items():
        for j, a in row:
            A[i][j] = a
    return A


def _comb(K, coeffs):
    """sum_j c_j K_j over the static nonzero coefficients: one fused expression."""
    out = None
    for j, c in coeffs:
        out = c * K[j] if out is None else out + c * K[j]
    return out


def _dense(x0, x1, K, h):
    """F_0..F_6 of the degree-7 dense output on the step x0 -> x1 (Hairer's contd8)."""
    d = x1 - x0
    return [d, h * K[0] - d, 2.0 * d - h * (K[12] + K[0])] + [h * _comb(K, row) for row in _D]


def _interp(x0, F, th):
    """X(th) = x0 + th (F0 + (1-th)(F1 + th (F2 + (1-th)(F3 + th (F4 + (1-th)(F5 + th F6))))))."""
    y = F[6] * th
    for i in (5, 4, 3, 2, 1, 0):
        y = (F[i] + y) * (th if i % 2 == 0 else 1.0 - th)
    return x0 + y


def _sum(v):
    """Sum over a short state vector as written-out adds: XLA on CPU hands even a 4-element
    reduction to a library call, which costs more than the step's arithmetic under vmap."""
    if v.shape[-1] > 32:
        return jnp.sum(v, axis=-1)
    out = v[..., 0]
    for i in range(1, v.shape[-1]):
        out = out + v[..., i]
    return out


def _rms(v):
    """RMS over the state as written-out adds, never a reduction: XLA on CPU picks a reduction's
    summation order by the batch's shape (10^4 lanes and 1024 lanes differ in the last bit), and a
    starting step one ulp apart changes every step after it (``stride_batch`` determinism)."""
    return jnp.sqrt(_sum(v * v) / v.shape[-1])


def _initial_step(f, x0, integ):
    """Hairer's starting step (scipy's select_initial_step), order 8."""
    f0 = f(x0)
    sc = integ.atol + jnp.abs(x0) * integ.rtol
    d0, d1 = _rms(x0 / sc), _rms(f0 / sc)
    h0 = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / jnp.maximum(d1, 1e-300))
    h0 = jnp.minimum(h0, integ.t_max)
    d2 = _rms((f(x0 + h0 * f0) - f0) / sc) / h0
    h1 = jnp.where(
        (d1 <= 1e-15) & (d2 <= 1e-15),
        jnp.maximum(1e-6, h0 * 1e-3),
        (0.01 / jnp.maximum(jnp.maximum(d1, d2), 1e-300)) ** (1.0 / 8.0),
    )
    return _sg(jnp.minimum(jnp.minimum(100.0 * h0, h1), integ.t_max))


def _select(values, index):
    out = values[0]
    for j in range(1, len(values)):
        out = jnp.where(index == j, values[j], out)
    return out


# the carries that take a tangent in a stride's jvp (``tangents.primed_jvp``): the state, the
# stages and time; with a parameter differentiated, the step size and its error too (a located
# event's time, which depends on the parameters, sets the step after it)
_TAKE_TANGENT = ("K", "t", "x", "x1")
_TAKE_TANGENT_P = ("h", "err_prev")


def _run(system: HybridSystem, integ, x0, p, dense: int, unroll: bool, lone: bool, prime=None):
    """The stride's loop; ``prime`` (optional) maps the kernel's initial carry to the loop's."""
    carry, body = _kernel(system, integ, x0, p, dense, unroll=unroll, lone=lone)
    c = lax.while_loop(lambda c: c["status"] == _RUNNING, body, carry if prime is None else prime(carry))
    samples = _samples(c, len(system.guard.phases), dense) if dense > 0 else None
    return c["t"], c["x"], c["status"], samples


def _flow_to_guard(system: HybridSystem, integ, x0, p, dense: int):
    """One stride's flow: the lone kernel for a stride on its own, the shared kernel for a
    ``vmap`` and for derivatives.

    With written-out stages, a stride on its own runs the lone kernel: the step's ``lax.cond``
    is a real branch there, so a step that goes on to locate its event does so in the same
    iteration, from the stages in hand plus the four dense ones, and the loop carries no
    stages. Under ``vmap`` the ``cond`` becomes a select that would pay for the located
    branch on every step, so a batch runs the shared kernel (``_kernel``), which spends one
    more iteration on a located step, in the slots of the ordinary stages. A traced stride
    cannot tell whether it is being batched: ``jax.custom_batching.custom_vmap`` gives the two
    their own programs. Both kernels take the same steps with the same arithmetic: their results
    are the same to the last bit (``tests/test_lean.py``).

    The ``jvp`` is the shared kernel's, as before (a ``jacfwd`` and a ``vmap`` of one run the
    same program), primed (``tangents.primed_jvp``): the loop starts with the tangents of the
    carries that take one written out, so that ``lax.while_loop``'s jvp and batching rules trace
    the body once each; a third less tracing for a ``jacfwd`` in the state, half for one in the
    parameters, the same compiled program. The looped stages (large fields) take the same ``jvp``.
    """
    unroll = _unrolls(lambda x: system.flow(x, p), x0) if integ.unroll is None else integ.unroll
    leaves, rebuild = flat((integ, p, x0))

    def kernel(lone):
        def run(*args, prime=None):
            integ_, p_, x0_ = rebuild(args)
            return _run(system, integ_, x0_, p_, dense, unroll, lone, prime)
        return run

    primal = None
    if unroll:
        primal = jax.custom_batching.custom_vmap(kernel(True))

        @primal.def_vmap
        def _batched(axis_size, in_batched, *args):
            del axis_size
            out = jax.vmap(kernel(False), in_axes=[0 if b else None for b in in_batched])(*args)
            return out, jax.tree.map(lambda _: True, out)

    def taking(live):
        return _TAKE_TANGENT + (_TAKE_TANGENT_P if live != [len(leaves) - 1] else ())  # x0: the last

    return primed_jvp(kernel(False), leaves, taking, primal)


def _flow_to_guard_batch(system: HybridSystem, integ, xs, p, lanes: int):
    """flow_to_guard over a batch xs (N, n) on ``lanes`` lanes, each refilled from the queue
    as soon as its stride ends, so that the loop runs about N * mean(steps) / lanes
    iterations instead of max(steps) for all N (lanes advance in lock step under vmap)."""
    N, n = xs.shape
    L = min(lanes, N)
    f = lambda x: system.flow(x, p)  # noqa: E731
    h0 = jax.vmap(lambda x: _initial_step(f, x, integ))(xs)
    init = jax.vmap(lambda x, h: _kernel(system, integ, x, p, 0, h)[0])
    body = jax.vmap(_kernel(system, integ, xs[0], p, 0, h0[0])[1])
    out = (jnp.zeros((N,), xs.dtype), jnp.zeros((N, n), xs.dtype), jnp.full((N,), StrideStatus.SOLVER_FAILED, jnp.int32))

    def step(s):
        c, item, active, queued, (t, x, st) = s
        c = body(c)
        done = active & (c["status"] != _RUNNING)
        slot = jnp.where(done, item, N)  # out of range: dropped
        t = t.at[slot].set(c["t"], mode="drop")
        x = x.at[slot].set(c["x"], mode="drop")
        st = st.at[slot].set(c["status"], mode="drop")
        new = queued + jnp.cumsum(done) - 1
        take = done & (new < N)
        src = jnp.minimum(new, N - 1)
        fresh = init(xs[src], h0[src])
        c = _rows_where(take, fresh, c)
        item = jnp.where(take, new, item)
        active = jnp.where(done, take, active)
        return c, item, active, queued + jnp.sum(done), (t, x, st)

    s = (init(xs[:L], h0[:L]), jnp.arange(L), jnp.ones((L,), bool), jnp.asarray(L), out)
    return lax.while_loop(lambda s: jnp.any(s[2]), step, s)[4]


def _walk_batch(domain, integ, xs, p, visit, memory, max_strides, lanes: int):
    """``walk_batch`` of a one-domain system on ``lanes`` lanes, refilled by item.

    A lane holds one item. When its stride ends, the reset and ``visit`` run, and the item
    either walks on in the same lane (the next stride starts from x_plus, as ``stride``
    would start it) or stops: its memory goes out and the lane takes the next queued item.
    So the loop runs about (strides walked) mean(steps) / lanes iterations, not, as a
    stride at a time does, max(steps) of every stride times the longest walk.
    """
    N, n = xs.shape
    L = min(lanes, N)
    f = lambda x: domain.flow(x, p)  # noqa: E731
    start = jax.vmap(lambda x: _kernel(domain, integ, x, p, 0, _initial_step(f, x, integ))[0])
    body = jax.vmap(_kernel(domain, integ, xs[0], p, 0, _initial_step(f, xs[0], integ))[1])
    jump = jax.vmap(lambda y: domain.jump(y, p))
    visit_all = jax.vmap(visit)
    strike = StrideStatus.STRIKE

    def step(s):
        c, x_in, item, k, mem, active, queued, out = s
        c = body(c)
        ended = active & (c["status"] != _RUNNING)
        _, x_minus, status, _ = fell_on_entry(domain, x_in, p, c["t"], c["x"], c["status"], batch=True)
        struck = status == strike
        x_plus = jnp.where(struck[:, None], jump(x_minus), jnp.nan)
        stop, new = visit_all(x_plus, status, mem)
        mem = _rows_where(ended, new, mem)
        finish = ended & (stop | ~struck | (k + 1 >= max_strides))
        slot = jnp.where(finish, item, N)  # out of range: dropped
        out = jax.tree.map(lambda o, m: o.at[slot].set(m, mode="drop"), out, mem)
        nxt = queued + jnp.cumsum(finish) - 1
        take = finish & (nxt < N)
        src = jnp.minimum(nxt, N - 1)
        walk_on = ended & ~finish
        x_next = jnp.where(take[:, None], xs[src], x_plus)
        restart = walk_on | take
        c = _rows_where(restart, start(x_next), c)
        x_in = jnp.where(restart[:, None], x_next, x_in)
        mem = _rows_where(take, jax.tree.map(lambda a: a[src], memory), mem)
        k = jnp.where(take, 0, jnp.where(walk_on, k + 1, k))
        item = jnp.where(take, nxt, item)
        active = jnp.where(finish, take, active)
        return c, x_in, item, k, mem, active, queued + jnp.sum(finish), out

    first = jax.tree.map(lambda a: a[:L], memory)
    zero = jnp.zeros((L,), jnp.int32)
    s = (start(xs[:L]), xs[:L], jnp.arange(L), zero, first, jnp.ones((L,), bool), jnp.asarray(L), memory)
    return lax.while_loop(lambda s: jnp.any(s[5]), step, s)[7]


def _unrolls(f, x0) -> bool:
    """Whether the stages of ``f`` (the vector field as a stride traces it) are written out:
    small vector fields are (fast loop bodies), large ones looped (compile time)."""
    return len(jax.make_jaxpr(f)(x0).jaxpr.eqns) <= _UNROLL_EQNS


def _kernel(system: HybridSystem, integ, x0, p, dense: int, h0=None, unroll=None, lone: bool = False):
    """(initial carry, loop body) of one stride from x0; h0 defaults to Hairer's starting step.

    ``unroll``: None chooses by the size of the vector field (``_unrolls``). ``lone`` (written-out
    stages only): the kernel of a stride on its own (``_flow_to_guard``), which locates an event
    in the iteration of its step and carries no stages; the default is the kernel that serves
    ``vmap`` and the refilled batches."""
    phases = system.guard.phases
    n_ph = len(phases)
    dirs = [c.direction for c in phases]
    fall = system.fall
    record = dense > 0
    n = x0.shape[-1]
    dt = x0.dtype
    f = lambda x: system.flow(x, p)  # noqa: E731

    def phase_value(x, phase):
        return _select([jnp.asarray(c.surface(x, p), dt) for c in phases], phase)

    def fall_value(x):
        return jnp.asarray(fall(x, p), dt)

    def signed_phase(y, phase):
        """The phase's surface at y, signed so that its crossing's after side is > 0."""
        return _select([1.0 if d == UP else -1.0 for d in dirs], phase) * phase_value(y, phase)

    if unroll is None:
        unroll = _unrolls(f, x0) if integ.unroll is None else integ.unroll
    if lone and not unroll:
        raise ValueError("_kernel: the lone kernel writes its stages out (unroll=True)")
    # written-out stages keep K as 16 separate buffers (no stacking and slicing on every step)
    pack = tuple if unroll else jnp.stack

    zero = jnp.zeros((), dt)
    carry = dict(
        t=zero,
        x=x0,
        h=_initial_step(f, x0, integ) if h0 is None else h0,
        h_next=zero,
        err_prev=jnp.asarray(1e-4, dt),
        rejected=jnp.asarray(False),
        phase=jnp.asarray(0, jnp.int32),
        status=jnp.asarray(_RUNNING, jnp.int32),
        steps=_first_step_count(x0, integ),
        locate=jnp.asarray(False),
        cross_p=jnp.asarray(False),
        cross_f=jnp.asarray(False),
        K=pack([jnp.zeros((n,), dt)] * 16),
        x1=x0,
    )
    # what the lone kernel need not carry from one iteration to the next: its step and the
    # located event are one iteration
    passing = ("h_next", "locate", "cross_p", "cross_f", "K", "x1")
    if lone:
        carry = {k: v for k, v in carry.items() if k not in passing}
    if record:
        S = integ.max_steps
        carry.update(
            rec_t0=jnp.full((S,), jnp.inf, dt),
            rec_h=jnp.ones((S,), dt),
            rec_x0=jnp.zeros((S, n), dt),
            rec_F=jnp.zeros((S, 7, n), dt),
            n_rec=jnp.asarray(0, jnp.int32),
            phase_end=jnp.zeros((n_ph,), dt),
        )

    def stages_unrolled(c):
        """The 12 stage slots: the step's stages, or (locate) K13 = f(x1) and the dense stages K14-16."""
        x, h, loc = c["x"], c["h"], c["locate"]
        K = list(c["K"])
        for s in range(12):
            inp = x if s == 0 else x + h * _comb(K, _A[s])
            if s < 4:
                inp = jnp.where(loc, c["x1"] if s == 0 else x + h * _comb(K, _A[12 + s]), inp)
                k = f(inp)
                K[12 + s] = jnp.where(loc, k, K[12 + s])
            else:
                k = f(inp)
            K[s] = jnp.where(loc, K[s], k)
        return K

    def stages_looped(c):
        """The same 12 slots as a fori_loop, so that a large vector field is traced once."""
        x, h, loc = c["x"], c["h"], c["locate"]
        rows = jnp.arange(16)[:, None]
        A16 = jnp.asarray(_dense_tableau(), dt)

        def slot(s, K):
            r = jnp.minimum(12 + s, 15)
            use_l = loc & (s < 4)
            Kn = jnp.where(rows < s, K, 0.0)  # rows not yet written may hold a failed step's NaN
            Kl = jnp.where(rows < r, K, 0.0)
            inp_n = x + h * (A16[s] @ Kn)
            inp_l = jnp.where(s == 0, c["x1"], x + h * (A16[r] @ Kl))
            k = f(jnp.where(use_l, inp_l, inp_n))
            K = K.at[s].set(jnp.where(loc, K[s], k))
            return K.at[r].set(jnp.where(use_l, k, K[r]))

        K = lax.fori_loop(0, 12, slot, c["K"])
        return [K[i] for i in range(16)]

    def step_stages(c):
        """The lone kernel's 12 stages of the step from x."""
        x, h = c["x"], c["h"]
        K = []
        for s in range(12):
            K.append(f(x if s == 0 else x + h * _comb(K, _A[s])))
        return K

    def dense_stages(c, K):
        """The lone kernel's K13 = f(x1) and the dense stages K14-16, after the step's 12."""
        x, h = c["x"], c["h"]
        K = list(K)
        for s in range(4):
            K.append(f(c["x1"] if s == 0 else x + h * _comb(K, _A[12 + s])))
        return K

    stages = step_stages if lone else stages_unrolled if unroll else stages_looped

    def step_end(c, t_new, x_new, h_next):
        """Advance to (t_new, x_new); the time limit clips the next step and ends the stride."""
        at_end = t_new >= integ.t_max * (1.0 - 1e-15)
        h = jnp.minimum(h_next, integ.t_max - _sg(t_new))
        return t_new, x_new, h, at_end

    def normal(c, K):
        x, h, t, phase = c["x"], c["h"], c["t"], c["phase"]
        y1 = x + h * _comb(K, _A[12])
        Ks = [_sg(k) for k in K]
        sc = integ.atol + integ.rtol * jnp.maximum(jnp.abs(_sg(x)), jnp.abs(_sg(y1)))
        e5, e3 = _comb(Ks, _E5) / sc, _comb(Ks, _E3) / sc
        n5, n3 = _sum(e5 * e5), _sum(e3 * e3)
        den = jnp.sqrt((n5 + 0.01 * n3) * n)
        err = jnp.abs(h) * n5 / jnp.where(den > 0, den, 1.0)
        finite = jnp.isfinite(_sum(_sg(y1)) + err)  # a NaN or inf anywhere makes the sum non-finite
        accept = finite & (err <= 1.0)
        e = jnp.where(finite, jnp.maximum(err, 1e-300), 1.0)
        fac_acc = jnp.clip(_SAFETY * e ** (-_EXPO) * c["err_prev"] ** _BETA, _MIN_FACTOR, _MAX_FACTOR)
        fac_acc = jnp.where(c["rejected"], jnp.minimum(fac_acc, 1.0), fac_acc)
        fac_rej = jnp.where(finite, jnp.clip(_SAFETY * e ** (-1.0 / 8.0), _MIN_FACTOR, 1.0), _MIN_FACTOR)
        h_prop = _sg(h * jnp.where(accept, fac_acc, fac_rej))
        xs, y1s = _sg(x), _sg(y1)
        hs = _sg(h)
        # the phase's surface, signed (after side > 0), and its slopes at the ends; K[11], the
        # stage at c = 1, stands in for f(y1)
        u0, d0 = jax.jvp(lambda y: signed_phase(y, phase), (xs,), (Ks[0] * hs,))
        u1, d1 = jax.jvp(lambda y: signed_phase(y, phase), (y1s,), (Ks[11] * hs,))
        cross_p = (u0 <= 0) & (u1 > 0)
        cross_f = (fall_value(xs) <= 0) & (fall_value(y1s) > 0) if fall is not None else jnp.asarray(False)
        # grazing: a crossing inside the step, through and back, shows at neither end; the
        # screen flags the steps that may hold one, to be examined on the dense output. The
        # fall is watched at the step ends (a walker's fall surface is not touched from below:
        # there gravity pulls the hip on through it); its root obeys the same rule.
        graze_p = screen(u0, d0, u1, d1)
        graze_f = False
        go_locate = accept & (cross_p | cross_f | graze_p | graze_f | record)
        advance = accept & ~go_locate
        t_adv, x_adv, h_adv, at_end = step_end(c, t + h, y1, h_prop)
        steps = c["steps"] + 1
        tiny = h_prop <= 1e-14 * jnp.maximum(1.0, jnp.abs(_sg(t)))
        status = jnp.where(
            advance & at_end,
            StrideStatus.NO_STRIKE,
            jnp.where((steps >= integ.max_steps) | (~accept & tiny), StrideStatus.SOLVER_FAILED, _RUNNING),
        )
        status = jnp.where(go_locate, _RUNNING, status)
        out = dict(c)
        out.update(
            t=jnp.where(advance, t_adv, t),
            x=jnp.where(advance, x_adv, x),
            h=jnp.where(advance, h_adv, jnp.where(go_locate, h, h_prop)),
            h_next=h_prop,
            err_prev=jnp.where(accept, jnp.maximum(err, 1e-4), c["err_prev"]),
            rejected=~accept,
            status=status.astype(jnp.int32),
            steps=steps,
            locate=go_locate,
            cross_p=(cross_p | graze_p) & go_locate,
            cross_f=((cross_f | graze_f) & go_locate) if fall is not None else jnp.asarray(False),
            x1=y1 if lone else jnp.where(go_locate, y1, c["x1"]),
        )
        if not lone:
            out["K"] = pack(K)
        return out

    def locate(c, K):
        x, h, t, phase = c["x"], c["h"], c["t"], c["phase"]
        F = _dense(x, c["x1"], K, h)
        Fs, xs, x1s, hs = [_sg(v) for v in F], _sg(x), _sg(c["x1"]), _sg(h)
        # The first crossing in the step (``crossing``: a dip through and back, a phase that
        # starts on its own surface) of one surface per lane, so that under vmap one loop
        # serves all lanes: the fall's if it may cross, else the phase's. If both may, and the
        # phase's surface may cross before the fall's root, the step is retried, halved up
        # to that root, so that the two separate.
        live_p, live_f = c["cross_p"], c["cross_f"]
        use_fall = live_f if fall is not None else jnp.asarray(False)
        K0, K12 = _sg(K[0]) * hs, _sg(K[12]) * hs  # K[12] = f(x1): exact end slopes

        def chosen(y):
            v = signed_phase(y, phase)
            return jnp.where(use_fall, fall_value(y), v) if fall is not None else v

        u0, d0 = jax.jvp(chosen, (xs,), (K0,))
        u1, d1 = jax.jvp(chosen, (x1s,), (K12,))
        found, th_r, F = first_crossing(
            lambda a, G: chosen(_interp(xs, [_sg(v) for v in G], a)), u0, d0, u1, d1, live_p | live_f, F
        )
        Fs = [_sg(v) for v in F]
        if fall is not None:
            th_end = jnp.where(found, th_r, 1.0)
            p0, pd0 = jax.jvp(lambda y: signed_phase(y, phase), (xs,), (K0,))
            pe, pde = jax.jvp(lambda a: signed_phase(_interp(xs, Fs, a), phase), (th_end,), (jnp.ones_like(th_end),))
            retry = live_p & live_f & screen(p0, pd0 * th_end, pe, pde * th_end)
            fell = use_fall & found & ~retry
        else:
            th_end, retry, fell = th_r, jnp.asarray(False), jnp.asarray(False)
        hit = ~use_fall & found
        event = hit | fell

        def value(y):
            v = phase_value(y, phase)
            return jnp.where(fell, fall_value(y), v) if fall is not None else v

        # th carries the implicit-function derivatives, -(s_x . dX + s_p . dp) / (s_x . X') and higher
        th = event_time(lambda a: value(_interp(x, F, a)), th_r)
        t_ev, x_ev = t + th * h, _interp(x, F, th)
        t_new = jnp.where(event, t_ev, t + h)
        x_new = jnp.where(event, x_ev, c["x1"])
        t_new, x_new, h_new, at_end = step_end(c, t_new, x_new, c["h_next"])
        t_new = jnp.where(retry, t, t_new)
        x_new = jnp.where(retry, x, x_new)
        h_new = jnp.where(retry, 0.5 * th_end * hs, h_new)
        last = phase == n_ph - 1
        status = jnp.where(
            fell,
            StrideStatus.FELL,
            jnp.where(
                hit & last,
                StrideStatus.STRIKE,
                jnp.where(~event & ~retry & at_end, StrideStatus.NO_STRIKE, _RUNNING),
            ),
        )
        out = dict(c)
        out.update(
            t=t_new,
            x=x_new,
            h=h_new,
            phase=jnp.where(hit & ~last, phase + 1, phase).astype(jnp.int32),
            status=status.astype(jnp.int32),
            locate=jnp.asarray(False),
            cross_p=jnp.asarray(False),
            cross_f=jnp.asarray(False),
            K=pack(K),
        )
        if record:
            i = c["n_rec"]
            keep = lambda new, old: jnp.where(retry, old, new)  # noqa: E731
            out.update(
                rec_t0=keep(c["rec_t0"].at[i].set(_sg(t)), c["rec_t0"]),
                rec_h=keep(c["rec_h"].at[i].set(hs), c["rec_h"]),
                rec_x0=keep(c["rec_x0"].at[i].set(xs), c["rec_x0"]),
                rec_F=keep(c["rec_F"].at[i].set(jnp.stack(Fs)), c["rec_F"]),
                n_rec=jnp.where(retry, i, i + 1),
                phase_end=keep(c["phase_end"].at[phase].set(_sg(t_new)), c["phase_end"]),
            )
        return out

    def body(c):
        K = stages(c)
        return lax.cond(c["locate"], locate, normal, c, K)

    def lone_body(c):
        K = stages(c)
        out = normal(c, K)
        carried = lambda o: {k: v for k, v in o.items() if k not in passing}  # noqa: E731
        return lax.cond(out["locate"], lambda o: carried(locate(o, dense_stages(o, K))), carried, out)

    return carry, (lone_body if lone else body)


def _samples(c, n_ph, m):
    """m equally spaced points of each phase, from the recorded dense outputs."""
    phase, t_end = c["phase"], c["t"]
    ends = jnp.where(jnp.arange(n_ph) < phase, c["phase_end"], _sg(t_end))
    starts = jnp.concatenate([jnp.zeros((1,), ends.dtype), ends[:-1]])
    ts = starts[:, None] + (ends - starts)[:, None] * jnp.linspace(0.0, 1.0, m)
    idx = jnp.clip(jnp.searchsorted(c["rec_t0"], ts, side="right") - 1, 0, jnp.maximum(c["n_rec"] - 1, 0))
    th = (ts - c["rec_t0"][idx]) / c["rec_h"][idx]
    F = [c["rec_F"][idx][..., i, :] for i in range(7)]
    xs = _interp(c["rec_x0"][idx], F, th[..., None])
    return ts, xs, jnp.arange(n_ph) <= phase


class LeanDOP853(AbstractIntegrator):
    """DOP853 with a PI controller and dense-output events, one ``lax.while_loop`` per stride.

    A drop-in integrator: ``gc.stride(system, x, p, LeanDOP853())``, ``find_gait(...,
    integrator=LeanDOP853())``; works under jit, vmap and jacfwd. ``solver`` is the diffrax
    solver that the event-free helpers (``flow_map``, ``saltation_jacobian``) use.
    ``unroll``: write the 12 stages out (fast for small vector fields) or loop over them
    (one trace of a large vector field: shorter compiles); None chooses by the size of f.
    Tolerances, time limit and step budget are checked by ``AbstractIntegrator``.
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    t_max: float = 20.0
    max_steps: int = eqx.field(static=True, default=4096)
    unroll: bool | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.unroll not in (None, True, False) or not isinstance(self.unroll, (bool, type(None))):
            raise UsageError(f"LeanDOP853: unroll must be None (automatic), True or False, got {self.unroll!r}",
                             "e.g. LeanDOP853(unroll=None)")

    @property
    def solver(self):
        import diffrax

        return diffrax.Dopri8()

    def settings(self) -> dict:
        """The base settings and ``unroll`` (None: chosen by the size of the vector field)."""
        return {**super().settings(), "unroll": self.unroll}

    def flow_to_guard(self, system: HybridSystem, x0, p, dense: int = 0):
        """Same contract as ``gaitcycle.hybrid.integrate.flow_to_guard``."""
        check_dense(dense, "LeanDOP853")
        return _flow_to_guard(system, self, jnp.asarray(x0, dtype=jnp.result_type(float)), p, dense)

    def flow_to_guard_batch(self, system: HybridSystem, xs, p, lanes: int = 1024):
        """(t, x_minus, status) for every row of xs (N, n); values only (no dense output).

        Runs ``lanes`` strides at a time and starts the next queued state in a lane as soon
        as its stride ends (``hybrid.lean._flow_to_guard_batch``), in place of the default
        ``vmap`` of ``AbstractIntegrator``.
        """
        if not (isinstance(lanes, int) and not isinstance(lanes, bool) and lanes > 0):
            raise UsageError(f"LeanDOP853: lanes must be a positive int, got {lanes!r}", "e.g. lanes=1024")
        xs = jnp.asarray(xs, dtype=jnp.result_type(float))
        if xs.ndim != 2 or xs.shape[0] == 0:
            raise UsageError(f"LeanDOP853: flow_to_guard_batch takes states of shape (N, n), N > 0, got {xs.shape}",
                             "stack the states into an (N, n) array")
        return _flow_to_guard_batch(system, self, xs, p, lanes)

    def walk_batch(self, system: HybridSystem, xs, p, visit, memory, max_strides, lanes: int = 1024):
        """``AbstractIntegrator.walk_batch`` with lanes refilled by item (``hybrid.lean._walk_batch``)
        for a one-domain system; a stride at a time (the default) for several domains."""
        if len(system.domains) != 1:
            return super().walk_batch(system, xs, p, visit, memory, max_strides, lanes)
        return _walk_batch(system.domains[0], self, xs, p, visit, memory, max_strides, lanes)
