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
is far shorter than the surface's oscillations: the error controller sees to that). If
u' changes sign between the ends, the critical point theta_c is found by safeguarded Newton
on u'; the step is then two monotone pieces, [0, theta_c] and [theta_c, 1], and the first
piece whose start has u <= 0 and whose end has u > 0 brackets the root, which is refined by
safeguarded Newton on u. Ordinary steps do not pay for this: ``screen`` decides from the
ends alone (values and slopes, a cubic Hermite of u with a margin far above the cubic's
error) whether a step may hold a crossing, and only those steps are examined on the
dense output.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

_ROOT_ITERS = 16  # safeguarded Newton on the interpolant, at most this many iterations
_ROOT_TOL = 1e-8  # ... stopping after a Newton step in theta below this
_SCREEN_MARGIN = 0.1  # a step is examined if the cubic comes within this fraction of its variation of u = 0


def _root(u, live=True, ends=None, through=None, bracket=None):
    """theta in [a, b] with u(theta) = 0, given u(a) <= 0 < u(b): Newton kept inside the bracket.

    ``bracket`` = (a, b), default (0, 1). Stops after a Newton step below _ROOT_TOL (quadratic
    convergence: the error left is of order its square; 3-4 steps from the secant start) or at
    _ROOT_ITERS. ``live`` False marks a lane with nothing to locate: under vmap, a step on
    which no lane locates costs no iterations (a fixed count would be paid by every lane on
    every step). ``ends``: (u(a), u(b)) if known. ``through`` is returned as the loop passed
    it on: its consumers then read one buffer (XLA on CPU would otherwise recompute a fused
    producer, such as the dense output, inside each of them). Returns (theta, through).
    """
    lo, hi = bracket if bracket is not None else (0.0, 1.0)
    u0, u1 = ends if ends is not None else (u(lo), u(hi))
    lo, hi = jnp.asarray(lo) + jnp.zeros_like(u0), jnp.asarray(hi) + jnp.zeros_like(u0)
    frac = u0 / (u0 - u1)
    th0 = jnp.clip(lo + jnp.where(jnp.isfinite(frac), frac, 0.5) * (hi - lo), lo, hi)

    def it(c):
        th, a, b, done0, i, thr = c
        v, dv = jax.jvp(u, (th,), (jnp.ones_like(th),))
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


def screen(u0, d0, u1, d1):
    """May u pass from <= 0 to > 0 on [0, 1]? From its end values u0, u1 and slopes d0, d1 (per unit theta).

    The cubic Hermite H of u is compared with 0 at its ends and its critical points in
    (0, 1); the margin, a tenth of the step's variation |d0| + |d1| + |u1 - u0|, is far above
    the cubic's error on an accepted step (of relative order h^4), so that a step this
    answers False for holds no crossing. Conservative: True is only a request to look.
    """
    D = u1 - u0
    c2 = 3.0 * D - 2.0 * d0 - d1
    c3 = d0 + d1 - 2.0 * D
    # H'(theta) = d0 + 2 c2 theta + 3 c3 theta^2 = 0, solved without cancellation
    disc = c2 * c2 - 3.0 * c3 * d0
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    q = -(c2 + jnp.where(c2 >= 0, sq, -sq))
    crit = []
    for th in (q / (3.0 * c3), d0 / q):
        th = jnp.where(jnp.isfinite(th) & (disc >= 0) & (th > 0) & (th < 1), th, 0.0)  # 0: the start, already counted
        crit.append(u0 + th * (d0 + th * (c2 + th * c3)))
    hi = jnp.maximum(jnp.maximum(u1, crit[0]), crit[1])
    lo = jnp.minimum(jnp.minimum(u0, crit[0]), crit[1])
    # the start counts for lo only: a phase that starts on its surface and leaves it to the
    # before side (u0 = 0, d0 < 0) is not examined
    margin = _SCREEN_MARGIN * (jnp.abs(d0) + jnp.abs(d1) + jnp.abs(D))
    return (hi > -margin) & (lo <= margin)


def first_crossing(u, u0, d0, u1, d1, live, through=None):
    """The first passage of u from <= 0 to > 0 on [0, 1] (the rule above).

    ``u(theta)`` the signed surface on the interpolant, elementwise in theta (a vector of
    surfaces is handled at once, each with its own theta); u0, u1 its end values, d0, d1 its
    end slopes (per unit theta), all without tangents. ``live`` False: nothing to locate.
    Returns (found, theta, through); theta is meaningless where found is False.
    """
    has_crit = live & (((d0 < 0) & (d1 > 0)) | ((d0 > 0) & (d1 < 0)))
    sig = jnp.where(d1 > 0, 1.0, -1.0)

    def du(th):
        return sig * jax.jvp(u, (th,), (jnp.ones_like(th),))[1]

    th_c, through = _root(du, has_crit, (sig * d0, sig * d1), through)
    u_c = jnp.where(has_crit, u(th_c), u1)
    th_c = jnp.where(has_crit, th_c, 1.0)
    first = (u0 <= 0) & (u_c > 0)  # piece [0, theta_c] (all of [0, 1] without a critical point)
    second = has_crit & (u_c <= 0) & (u1 > 0)  # piece [theta_c, 1]
    found = live & (first | second)
    a = jnp.where(first, 0.0, th_c)
    b = jnp.where(first, th_c, 1.0)
    ua = jnp.where(first, u0, u_c)
    ub = jnp.where(first, u_c, u1)
    th, through = _root(u, found, (ua, ub), through, (a, b))
    return found, th, through
