"""Validated Taylor flow in ball arithmetic: one step of the C¹-Lohner method.

For ẋ = f(x) the Taylor coefficients of the solution through x₀ follow from
x_{k+1} = f(x)_k / (k + 1), where f(x)_k is the k-th coefficient of f evaluated on the
truncated series x(t) = Σ_{j≤k} x_j t^j (automatic differentiation on ``arb_series``).
The variational equation V̇ = Df(x(t)) V, V(0) = I, has coefficients
V_{k+1} = (1/(k+1)) Σ_{l≤k} A_l V_{k−l}, with A_l the coefficients of Df(x(t)).

One step of length h from a set X = x̂ + B r (x̂ a point, B a matrix, r a ball vector):

* **A-priori enclosure** (Picard–Lindelöf box test): a box E with X + [0,h]·f(E) ⊂ int E
  contains x(τ) for all τ ∈ [0,h] and x(0) ∈ X. Over E, ‖V(τ) − I‖∞ ≤ exp(h‖|Df(E)|‖∞) − 1
  (Grönwall), which gives the a-priori enclosure W of V.
* **Remainder**: x(τ) = Σ_{k≤p} x_k(x̂) τ^k + x_{p+1}(E) τ^{p+1} (Lagrange form, componentwise,
  with the (p+1)-th coefficient evaluated on the enclosure), likewise for V with (E, W).
* **Mean-value form**: φ_τ(x) ∈ φ_τ(x̂) + V(τ; X)·(x − x̂) for x ∈ X, with V over the hull of X
  (convex, so it holds the segment from x̂ to x).
* **Lohner's QR**: the new set is x̂' + B' r' with x̂' = mid φ_h(x̂), B' = Q from the QR
  factorisation of mid(V B) (columns sorted by their length times the width of r), and
  r' = (B'⁻¹ V B) r + B'⁻¹ (φ_h(x̂) − x̂'), B'⁻¹ enclosed by Arb. Rotating the box with the flow
  keeps the wrapping effect from growing the enclosure step after step (Lohner 1987).

The C¹ part, Φ = ∂φ/∂x₀ from the stride's start, is carried as the interval matrix product
Φ' = V(h; X) Φ.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

from .balls import BallModel

__all__ = ["Step", "LohnerSet", "advance", "arb_context", "short_float", "step", "step_size", "taylor_coefficients"]


def _fl():
    import flint

    return flint


@contextlib.contextmanager
def arb_context(order: int, prec: int = 53):
    """Arb's working precision (bits) and its series cap (python-flint truncates every series
    operation at ``ctx.cap`` terms, 10 by default) for Taylor order ``order``; restored after."""
    ctx = _fl().ctx
    old = ctx.prec, ctx.cap
    ctx.prec, ctx.cap = prec, max(old[1], order + 4)
    try:
        yield
    finally:
        ctx.prec, ctx.cap = old


def _coef(v, k):
    fl = _fl()
    if isinstance(v, fl.arb_series):
        if v.prec <= k:  # a truncated series would silently drop terms: never read past its precision
            raise RuntimeError(f"internal: a series of precision {v.prec} read at order {k} (arb_context not set?)")
        return v[k] if k < len(v) else fl.arb(0)
    return v if k == 0 else fl.arb(0)


def taylor_coefficients(bm: BallModel, x0, order: int):
    """Coefficients x_0..x_order (lists of balls) of the solution of ẋ = f(x) through the ball vector x0."""
    fl = _fl()
    coeffs = [[fl.arb(c)] for c in x0]
    for k in range(order):
        xs = [fl.arb_series(c, prec=k + 1) for c in coeffs]
        f = bm.flow_only.run(xs)
        for i in range(bm.n):
            coeffs[i].append(_coef(f[i], k) / (k + 1))
    return [[coeffs[i][k] for i in range(bm.n)] for k in range(order + 1)]


def _jacobian_series(bm: BallModel, xcoeffs, length: int):
    """A_0..A_{length−1}: the Taylor coefficients of Df(x(t)) as arb_mat."""
    fl = _fl()
    n = bm.n
    xs = [fl.arb_series([xcoeffs[k][i] for k in range(length)], prec=length) for i in range(n)]
    out = bm.flow.run(xs)[n:]
    return [fl.arb_mat(n, n, [_coef(out[j], l) for j in range(n * n)]) for l in range(length)]


def _variational(A, V0, order: int):
    """V_0..V_order of V̇ = A(t) V from V(0) = V0 (arb_mat)."""
    V = [V0]
    for k in range(order):
        acc = A[0] * V[k]
        for l in range(1, k + 1):
            acc = acc + A[l] * V[k - l]
        V.append(acc / (k + 1))
    return V


def _horner(cs, tau):
    out = cs[-1]
    for c in reversed(cs[:-1]):
        out = out * tau + c
    return out


@dataclass
class LohnerSet:
    """The set x̂ + B r: ``center`` floats (exact balls), ``B`` an arb_mat, ``r`` an n×1 arb_mat."""

    center: list
    B: object
    r: object

    def hull(self):
        fl = _fl()
        Br = self.B * self.r
        return [fl.arb(c) + Br[i, 0] for i, c in enumerate(self.center)]


@dataclass
class Step:
    """One validated step: ``at(τ)`` encloses x(τ) for every start in the set, τ ∈ [0, h] (a ball)."""

    h: float
    order: int
    x_coeffs: list      # point trajectory through x̂: x_0..x_p
    Rx: list            # (p+1)-th coefficient over the a-priori enclosure
    V_coeffs: list      # V_0..V_p over the hull of the set
    RV: object
    start: LohnerSet

    def x_point(self, tau):
        p = self.order
        rem = [r * tau ** (p + 1) for r in self.Rx]
        return [_horner([c[i] for c in self.x_coeffs], tau) + rem[i] for i in range(len(self.Rx))]

    def V(self, tau):
        p = self.order
        return _horner(self.V_coeffs, tau) + self.RV * tau ** (p + 1)

    def at(self, tau):
        """An enclosure of {φ_τ(x) : x in the start set}, and V(τ) over its hull."""
        V = self.V(tau)
        y = self.x_point(tau)
        d = (V * self.start.B) * self.start.r
        return [y[i] + d[i, 0] for i in range(len(y))], V


def _inflate(v, factor=1.5, floor=1e-14):
    fl = _fl()
    return fl.arb(v.mid(), v.rad() * factor + floor * (1 + abs(float(v.mid()))))


def _a_priori(bm, X, h):
    """A box E ⊃ {x(τ) : τ ∈ [0,h], x(0) ∈ X} by the Picard–Lindelöf test, or None."""
    fl = _fl()
    tau = fl.arb(h / 2, h / 2)
    f = bm.flow_only.run(X)
    E = [_inflate(x + tau * fi) for x, fi in zip(X, f)]
    for _ in range(4):
        f = bm.flow_only.run(E)
        trial = [x + tau * fi for x, fi in zip(X, f)]
        if all(e.contains_interior(t) for e, t in zip(E, trial)):
            return E
        E = [_inflate(t.union(e)) for t, e in zip(trial, E)]
    return None


def step_size(bm, x_coeffs, order, tol=1e-18, hmax=0.5):
    """h from the decay of the point coefficients: |x_p| h^p ≈ tol."""
    h = hmax
    for k in (order - 1, order):
        for c in x_coeffs[k]:
            a = abs(float(c.mid()))
            if a > 0:
                h = min(h, (tol / a) ** (1.0 / k))
    return h


def short_float(h: float) -> float:
    """h rounded down to a 24-bit mantissa: then h/2, h·j/8 and h/16 are exact, and so are the
    balls [0, h] and [h·j/8, h·(j+1)/8] (Arb's radii carry 30 bits), which the remainder's
    validity on [0, h] needs."""
    m, e = math.frexp(h)
    return math.ldexp(math.floor(m * 2**24), e - 24)


def step(bm: BallModel, S: LohnerSet, h: float, order: int, x_coeffs=None, rem_tol: float = 1e-16):
    """The validated step of length h (or shorter where the a-priori test needs it): returns
    ``(Step, h)``, or ``(None, reason)``."""
    fl = _fl()
    n = bm.n
    X = S.hull()
    if x_coeffs is None:
        x_coeffs = taylor_coefficients(bm, [fl.arb(c) for c in S.center], order)
    for _ in range(16):
        h = short_float(h)
        E = _a_priori(bm, X, h)
        if E is None:
            h *= 0.5
            continue
        # remainder of x over E; the step shrinks until it is below rem_tol (per unit of state)
        cE = taylor_coefficients(bm, E, order + 1)
        Rx = cE[order + 1]
        rem = max(float(abs(r).upper()) for r in Rx) * h ** (order + 1)
        if rem <= rem_tol:
            break
        h *= min(0.5, 0.9 * (rem_tol / rem) ** (1.0 / (order + 1)))
    else:
        return None, "the a-priori (Picard–Lindelöf) enclosure or its remainder failed at every step size tried"
    # the variational coefficients over the hull X, and their remainder over (E, W)
    cX = taylor_coefficients(bm, X, order)
    A_X = _jacobian_series(bm, cX, order)
    V_coeffs = _variational(A_X, fl.arb_mat(np.eye(n).tolist()), order)
    A_E = _jacobian_series(bm, cE, order + 1)
    a = max(sum((abs(A_E[0][i, j])).upper() for j in range(n)) for i in range(n))
    delta = (fl.arb(h) * a).exp() - 1
    d = fl.arb(0, delta.upper())
    W = fl.arb_mat([[fl.arb(1 if i == j else 0) + d for j in range(n)] for i in range(n)])
    RV = _variational(A_E, W, order + 1)[order + 1]
    return Step(h=h, order=order, x_coeffs=x_coeffs, Rx=Rx, V_coeffs=V_coeffs, RV=RV, start=S), h


def advance(st: Step, tau=None):
    """The Lohner set at the end of the step (or at ``tau``), and V there."""
    fl = _fl()
    tau = fl.arb(st.h) if tau is None else tau
    S = st.start
    V = st.V(tau)
    y = st.x_point(tau)
    C = V * S.B
    n = len(y)
    center = [float(v.mid()) for v in y]
    Cmid = np.array([[float(C[i, j].mid()) for j in range(n)] for i in range(n)])
    rw = np.array([float(S.r[j, 0].rad()) for j in range(n)])
    order = np.argsort(-(np.linalg.norm(Cmid, axis=0) * (rw + 1e-300)), kind="stable")
    Q, _ = np.linalg.qr(Cmid[:, order])
    if not np.all(np.isfinite(Q)):
        Q = np.eye(n)
    B = fl.arb_mat(Q.tolist())
    Binv = B.inv()
    resid = fl.arb_mat([[y[i] - fl.arb(center[i])] for i in range(n)])
    r = (Binv * C) * S.r + Binv * resid
    return LohnerSet(center, B, r), V
