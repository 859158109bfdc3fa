"""The stride map and its derivative enclosed over a box, and the Krawczyk existence test.

In the section's coordinates z (``model.section``), P(z) = c(Δ(φ_{T(z)}(ℓ(z)))) with ℓ the
lift, c the chart, Δ the reset and T the strike time. Over a box Z = ẑ + [−ρ, ρ]^m:

* P(ẑ) is enclosed by the validated stride from the (nearly) point set ℓ(ẑ);
* DP(Z) ∋ DP(z) for every z ∈ Z, enclosed as
  Dc(x⁺) · DΔ(x⁻) · (I − f hₓᵀ / (hₓ·f))(x⁻) · Φ(T, ℓ(Z)) · Dℓ(Z), every factor evaluated on the
  enclosures of x⁻ = φ_T(ℓ(Z)) and x⁺ = Δ(x⁻) (the saltation matrix: the strike time's own
  derivative −hₓᵀΦ/(hₓ·f), folded in).

Krawczyk (1969), in Moore's and Neumaier's form: with C ≈ (mid DF)⁻¹ for F(z) = P(z) − z,

    K(Z) = ẑ − C F(ẑ) + (I − C DF(Z)) (Z − ẑ).

Every zero of F in Z lies in K(Z); if K(Z) ⊂ int Z, F has exactly one zero in Z (and C is
invertible). Where K(Z) ⊄ int Z nothing is claimed: the box is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .balls import BallModel, NotEvaluable
from .event import NotProved, flow_to_strike
from .taylor import LohnerSet, arb_context

__all__ = ["StrideEnclosure", "Existence", "stride_enclosure", "existence"]


def _fl():
    import flint

    return flint


@dataclass
class StrideEnclosure:
    """P(ẑ) (balls), DP(Z) (m×m arb_mat), T(ẑ) and T(Z) (balls), the post-impact box ℓ(Z) (balls),
    validated steps in the box's stride."""

    P_center: list
    DP: object
    T_center: object
    T_box: object
    x_box: list
    steps: int


def _set_from(bm: BallModel, zhat, Z):
    """The Lohner set ⊃ ℓ(Z) in mean-value form ℓ(ẑ) + Dℓ(Z)(Z − ẑ), and Dℓ(Z)."""
    fl = _fl()
    n, m = bm.n, bm.m
    out_c = bm.lift.run([fl.arb(v) for v in zhat])
    out_Z = bm.lift.run(Z)
    Dl = fl.arb_mat(n, m, out_Z[n:])
    dz = fl.arb_mat([[z - fl.arb(v)] for z, v in zip(Z, zhat)])
    d = Dl * dz
    center = [float(v.mid()) for v in out_c[:n]]
    r = fl.arb_mat([[out_c[i] - fl.arb(center[i]) + d[i, 0]] for i in range(n)])
    return LohnerSet(center, fl.arb_mat(np.eye(n).tolist()), r), Dl


def _mean_value(program, xs, n_out):
    """g(X) ⊂ g(x̂) + Dg(X)(X − x̂), x̂ = mid X, for a program returning ``[*g, *Dg]``: an
    enclosure of the image free of the dependency blow-up of evaluating g on X directly."""
    fl = _fl()
    centre = [fl.arb(v.mid()) for v in xs]
    g = program.run(centre)[:n_out]
    J = program.run(xs)[n_out:]
    n = len(xs)
    return [g[i] + sum((J[i * n + j] * (xs[j] - centre[j]) for j in range(n)), fl.arb(0)) for i in range(n_out)]


def stride_enclosure(bm: BallModel, zhat, radius, *, order: int = 20, point_only: bool = False) -> StrideEnclosure:
    """P(ẑ), DP(Z) and T over Z = ẑ ± radius (raises ``NotProved``); with ``point_only``, P(ẑ)
    and T(ẑ) alone (DP None)."""
    with arb_context(order):
        return _stride_enclosure(bm, zhat, radius, order, point_only)


def _stride_enclosure(bm, zhat, radius, order, point_only):
    fl = _fl()
    n, m = bm.n, bm.m
    zhat = [float(v) for v in zhat]
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (m,))
    Z = [fl.arb(v, float(r)) for v, r in zip(zhat, radius)]
    S_point, _ = _set_from(bm, zhat, [fl.arb(v) for v in zhat])
    point = flow_to_strike(bm, S_point, order=order)
    xp = _mean_value(bm.reset, point.x_minus, n)
    P_center = _mean_value(bm.chart, xp, m)
    if point_only:
        return StrideEnclosure(P_center=P_center, DP=None, T_center=point.T, T_box=point.T,
                               x_box=S_point.hull(), steps=point.steps)
    S_box, Dl = _set_from(bm, zhat, Z)
    box = flow_to_strike(bm, S_box, order=order)
    xm = box.x_minus
    f = bm.flow_only.run(xm)
    g = bm.surfaces[-1].run(xm)
    hdot, grad = g[1], g[2:]
    if not (hdot > 0 or hdot < 0):
        raise NotProved("the guard's rate hₓ·f at the strike is not bounded away from zero")
    Sal = fl.arb_mat([[(1 if i == j else 0) - f[i] * grad[j] / hdot for j in range(n)] for i in range(n)])
    rr = bm.reset.run(xm)
    x_plus, DD = rr[:n], fl.arb_mat(n, n, rr[n:])
    Dc = fl.arb_mat(m, n, bm.chart.run(x_plus)[m:])
    DP = Dc * DD * Sal * box.Phi * Dl
    return StrideEnclosure(P_center=P_center, DP=DP, T_center=point.T, T_box=box.T,
                           x_box=S_box.hull(), steps=box.steps)


@dataclass
class Existence:
    """The Krawczyk test on Z = ẑ ± radius: ``proved`` (K(Z) ⊂ int Z), ``reason``, ``K`` (balls),
    and the stride enclosure it used (None where the stride could not be enclosed)."""

    proved: bool
    reason: str
    K: list
    stride: StrideEnclosure | None


def existence(bm: BallModel, zhat, radius, *, order: int = 20) -> Existence:
    """Krawczyk's test for a unique fixed point of P in ẑ ± radius."""
    fl = _fl()
    m = bm.m
    zhat = [float(v) for v in zhat]
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (m,))
    try:
        st = stride_enclosure(bm, zhat, radius, order=order)
    except (NotProved, NotEvaluable) as e:
        return Existence(False, f"the stride over the box could not be enclosed: {e.args[0]}", [], None)
    except (ZeroDivisionError, ValueError) as e:  # a ball division by a ball holding zero, in flint
        return Existence(False, f"the stride over the box could not be enclosed: {type(e).__name__}: {e}", [], None)
    with arb_context(order):
        return _krawczyk(st, zhat, radius, m)


def _krawczyk(st, zhat, radius, m):
    fl = _fl()
    eye = fl.arb_mat(np.eye(m).tolist())
    DF = st.DP - eye
    mid = np.array([[float(DF[i, j].mid()) for j in range(m)] for i in range(m)])
    try:
        C_np = np.linalg.inv(mid)
    except np.linalg.LinAlgError:
        return Existence(False, "mid DF is singular (a multiplier at 1?)", [], st)
    if not np.all(np.isfinite(C_np)):
        return Existence(False, "mid DF is singular (a multiplier at 1?)", [], st)
    C = fl.arb_mat(C_np.tolist())
    F = fl.arb_mat([[st.P_center[i] - fl.arb(zhat[i])] for i in range(m)])
    dZ = fl.arb_mat([[fl.arb(0, float(r))] for r in radius])
    Kv = fl.arb_mat([[fl.arb(v)] for v in zhat]) - C * F + (eye - C * DF) * dZ
    K = [Kv[i, 0] for i in range(m)]
    Z = [fl.arb(v, float(r)) for v, r in zip(zhat, radius)]
    inside = all(z.contains_interior(k) for z, k in zip(Z, K))
    if inside:
        return Existence(True, "K(Z) ⊂ int Z: exactly one fixed point of the stride map in Z", K, st)
    worst = max(range(m), key=lambda i: float(abs(K[i] - Z[i].mid()).upper()) / float(radius[i]))
    return Existence(False, f"K(Z) ⊄ int Z (coordinate {worst}: K = {K[worst]}, Z = {Z[worst]})", K, st)
