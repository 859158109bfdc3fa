"""Directed crossings of a surface inside one step, on the step's dense output: the grazing-aware event.

Both integrators (``integrate.Integrator`` and ``lean.LeanDOP853``) locate events with these
functions, so that they follow one rule. On a step, ``u(theta)``, theta in [0, 1], is the
surface value on the interpolant, signed so that the crossing's "after" side is u > 0.

**The rule.** The event is the *first* passage of u from u <= 0 to u > 0 on the step: the
smallest root theta* with u <= 0 somewhere before it and u > 0 just after it. A sign test at
the step's ends alone would miss a dip through the surface and back within one step, and
would take the wrong root when the step holds two (a phase that starts on its own surface,
as the strike phase does at the scuff, where u = 0 and u falls). A *tangency*, u touching 0
from the before side without passing, is not a crossing (the foot touches the ground with
zero approach speed and leaves it: no impact); u must reach the after side strictly.

**Method.** Within one accepted step u is taken to have at most one critical point (a step
is far shorter than the surface's oscillations: the error controller sees to that). Where
the sign of u at that point decides -- a maximum with both ends on the before side, or a
minimum after a start on or beyond the surface -- it is found by safeguarded Newton on u';
the step is then two monotone pieces, [0, theta_c] and [theta_c, 1], and the first piece
whose start has u <= 0 and whose end has u > 0 brackets the root, refined by safeguarded
Newton on u from the cubic Hermite's root. Ordinary steps do not pay for this: ``screen``
decides from the ends alone (values and slopes) whether an extremum inside the step can
hide a crossing, and only those steps, and those whose ends show one, are examined on the
dense output.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax

_ROOT_ITERS = 16  # safeguarded Newton on the interpolant, at most this many iterations
_ROOT_TOL = 1e-8  # ... stopping after a Newton step in theta below this
_CUBIC_ITERS = 4  # Newton steps on the cubic Hermite for the root's first iterate
_SCREEN_MARGIN = 0.05  # ... of the end slopes: the screen's allowance (see ``screen``)


def _root(u, live=True, ends=None, through=None, bracket=None, start=None, with_through=False):
    """theta in [a, b] with u(theta) = 0, given u(a) <= 0 < u(b): Newton kept inside the bracket.

    ``u(theta)``, or with ``with_through`` ``u(theta, through)``, evaluated on the buffer the loop carries.

    ``bracket`` = (a, b), default (0, 1). Stops after a Newton step below _ROOT_TOL (quadratic
    convergence: the error left is of order its square; 3-4 steps from the secant start) or at
    _ROOT_ITERS. ``live`` False marks a lane with nothing to locate: under vmap, a step on
    which no lane locates costs no iterations (a fixed count would be paid by every lane on
    every step). ``ends``: (u(a), u(b)) if known; ``start``: the first iterate (default: the secant). ``through`` is returned as the loop passed
    it on: its consumers then read one buffer (XLA on CPU would otherwise recompute a fused
    producer, such as the dense output, inside each of them). Returns (theta, through).
    """
    lo, hi = bracket if bracket is not None else (0.0, 1.0)
    if not with_through:
        u = (lambda f: lambda th, thr: f(th))(u)
    u0, u1 = ends if ends is not None else (u(lo, through), u(hi, through))
    lo, hi = jnp.asarray(lo) + jnp.zeros_like(u0), jnp.asarray(hi) + jnp.zeros_like(u0)
    frac = u0 / (u0 - u1)
    th0 = lo + jnp.where(jnp.isfinite(frac), frac, 0.5) * (hi - lo) if start is None else start
    th0 = jnp.clip(th0, lo, hi)

    def it(c):
        th, a, b, done0, i, thr = c
        v, dv = jax.jvp(lambda a: u(a, thr), (th,), (jnp.ones_like(th),))
        a = jnp.where(v <= 0, th, a)
        b = jnp.where(v > 0, th, b)
        tn = th - v / dv
        ok = jnp.isfinite(tn) & (tn >= a) & (tn <= b)
        tn = jnp.where(v == 0, th, jnp.where(ok, tn, 0.5 * (a + b)))
        # a Newton step below _ROOT_TOL leaves an error of order its square: take it and stop
        done = (v == 0) | (ok & (jnp.abs(tn - th) <= _ROOT_TOL)) | (b - a <= 1e-15)
        tn, done = jnp.where(done0, th, tn), done0 | done  # a vector of roots: the finished ones stay
        thr = jax.tree.map(lambda v: v + 0.0 * jnp.ravel(tn)[0], thr)  # not provably invariant: XLA keeps it a buffer
        return tn, a, b, done, i + 1, thr

    c = (th0, lo, hi, ~jnp.asarray(live), jnp.asarray(0, jnp.int32), through)
    c = lax.while_loop(lambda c: ~jnp.all(c[3]) & (c[4] < _ROOT_ITERS), it, c)
    return c[0], c[5]


def _tangents(u0, d0, u1, d1):
    """Where the tangent lines at the step's ends meet: (theta_x, value). Where u' changes sign
    and u is concave (a maximum inside) the value bounds max u from above; convex (a minimum
    inside), min u from below."""
    den = d0 - d1
    th = (u1 - u0 - d1) / jnp.where(den != 0, den, 1.0)
    th = jnp.clip(jnp.where(jnp.isfinite(th), th, 0.5), 0.0, 1.0)
    return th, u0 + d0 * th


def screen(u0, d0, u1, d1):
    """May u pass from <= 0 to > 0 on [0, 1] where its ends do not show it? From its end values
    u0, u1 and slopes d0, d1 (per unit theta; d1 may be approximate).

    Only an extremum inside the step can hide a crossing (a step that ends short of the
    surface, still rising, leaves the crossing to the next step, whose ends show it): a
    maximum (u' from + to -) that may reach the after side, or a minimum that may reach the
    before side after a start beyond it (a phase starting on its own surface). The extremum
    is bounded by the meeting point of the end tangents (exactly, for a concave or convex u);
    the margin, ``_SCREEN_MARGIN`` of the end slopes, covers the step's departure from that
    shape and an approximate d1, and slopes near zero count as either sign. Conservative:
    True is only a request to look.
    """
    _, v = _tangents(u0, d0, u1, d1)
    m = _SCREEN_MARGIN * (jnp.abs(d0) + jnp.abs(d1))
    top = (d0 > -m) & (d1 < m) & (u1 <= 0) & (jnp.maximum(v, jnp.maximum(u0, u1)) > -m)
    bottom = (d0 < m) & (d1 > -m) & (u1 > 0) & (jnp.minimum(v, jnp.minimum(u0, u1)) <= m)
    return top | bottom


def first_crossing(u, u0, d0, u1, d1, live, through=None):
    """The first passage of u from <= 0 to > 0 on [0, 1] (the rule above).

    ``u(theta, through)`` the signed surface on the interpolant (``through``: the buffer passed
    on by ``_root``, the dense output, so that each evaluation reads it rather than
    recomputing it); u0, u1 its end values, d0, d1 its end slopes (per unit theta), all
    without tangents. ``live`` False: nothing to locate. Returns (found, theta, through);
    theta is meaningless where found is False.

    Where the sign of u at a critical point decides -- a dip towards the after side with both
    ends before it, or a minimum after a start on or beyond the surface (a phase that starts
    on its own surface) -- the critical point is found by Newton on u', from the cubic
    tangents' meeting point, and splits the step into monotone pieces. Everywhere else [0, 1] holds one
    sign change from <= 0 to > 0 at most, and no extra loop runs.
    """
    top = (d0 > 0) & (d1 < 0)  # a maximum inside
    bottom = (d0 < 0) & (d1 > 0)  # a minimum inside
    need = live & ((top & (u0 <= 0) & (u1 <= 0)) | (bottom & (u0 >= 0) & (u1 > 0)))
    th_e, _ = _tangents(u0, d0, u1, d1)
    sig = jnp.where(d1 > 0, 1.0, -1.0)

    def du(th, thr):
        return sig * jax.jvp(lambda a: u(a, thr), (th,), (jnp.ones_like(th),))[1]

    def refine(thr):
        th_n, thr = _root(du, need, (sig * d0, sig * d1), thr, start=th_e, with_through=True)
        return th_n, u(th_n, thr), thr

    th_n, u_n, through = refine(through)
    th_c = jnp.where(need, th_n, 1.0)
    u_c = jnp.where(need, u_n, u1)
    first = (u0 <= 0) & (u_c > 0)  # piece [0, theta_c] (all of [0, 1] without a critical point)
    second = need & (u_c <= 0) & (u1 > 0)  # piece [theta_c, 1]
    found = live & (first | second)
    a = jnp.where(first, 0.0, th_c)
    b = jnp.where(first, th_c, 1.0)
    ua = jnp.where(first, u0, u_c)
    ub = jnp.where(first, u_c, u1)
    # start Newton at the root of the cubic Hermite (a few Newton steps on the cubic, no
    # loop): two steps on u from there, against four from the secant
    D = u1 - u0
    c2, c3 = 3.0 * D - 2.0 * d0 - d1, d0 + d1 - 2.0 * D
    frac = ua / (ua - ub)
    th = jnp.clip(a + jnp.where(jnp.isfinite(frac), frac, 0.5) * (b - a), a, b)
    for _ in range(_CUBIC_ITERS):
        H = u0 + th * (d0 + th * (c2 + th * c3))
        dH = d0 + th * (2.0 * c2 + 3.0 * th * c3)
        tn = th - H / dH
        th = jnp.where(jnp.isfinite(tn), jnp.clip(tn, a, b), th)
    th, through = _root(u, found, (ua, ub), through, (a, b), start=th, with_through=True)
    return found, th, through


def event_time(value, theta):
    """theta*, a root of ``value(theta)`` located without tangents, with its implicit derivatives.

    The search (``first_crossing``) runs on values under ``stop_gradient``; this attaches the
    implicit-function derivatives of the root, v(theta*(q), q) = 0, to every order:

        d theta* = -(dv/dq . dq) / (dv/dtheta),

    evaluated at (theta*, q) with both differentiable, so that jacfwd of jacfwd (the second
    derivatives of a stride map, as the Melnikov analysis needs) is exact for the frozen steps,
    not only the first. A single Newton correction from the root, theta - (v - sg(v)) / sg(v'),
    gets the first derivative right and the second wrong (it forgets that theta* moves).
    The primal value is ``theta`` unchanged: nothing is evaluated outside differentiation.
    q is everything ``value`` closes over (the step's state and interpolant, the parameters);
    it is hoisted from the traced function, integer and boolean values included.
    """
    theta = lax.stop_gradient(theta)
    closed = jax.make_jaxpr(value)(theta)
    return _implicit_root(functools.partial(_evaluate, closed.jaxpr), theta, tuple(closed.consts))


def _evaluate(jaxpr, theta, q):
    return jax.core.eval_jaxpr(jaxpr, list(q), theta)[0]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit_root(fn, theta, q):
    return theta


@_implicit_root.defjvp
def _implicit_root_jvp(fn, primals, tangents):
    theta, q = primals
    _, dq = tangents
    th = _implicit_root(fn, theta, q)  # differentiable again: higher derivatives go through this rule
    _, v_th = jax.jvp(lambda a: fn(a, q), (th,), (jnp.ones_like(th),))
    _, v_q = jax.jvp(lambda r: fn(th, r), (q,), (dq,))
    # A root where the surface's slope is exactly zero (an arming crossing that starts on its
    # surface at rest, as a knee that starts straight and still) has no derivative; its tangent
    # is taken as zero rather than inf or NaN, which would poison the whole Jacobian. For an
    # arming crossing the stride does not depend on its time (the flow goes on from the same
    # trajectory); a strike at an exact tangency is not differentiable in any case.
    flat = v_th == 0
    return th, jnp.where(flat, 0.0, -v_q / jnp.where(flat, 1.0, v_th))
