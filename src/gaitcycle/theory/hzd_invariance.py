"""Is the hybrid zero dynamics of a natural gait invariant? Section V of Freidovich, Mettin, Shiriaev & Spong.

A cycle found by the reduced search (``theory.vhc``) defines the constraint φ_* and the
2-dimensional set (31)

    Z = {(q1, q2, q̇1, q̇2): q2 = φ_*(q1), q̇2 = φ_*'(q1) q̇1}.

Its intersections with the impact surface S are two curves. Just before the strike
q⁻ = (c, g) is fixed (φ_*(c) = g, (c, g) ∈ S), so γ₋ = {(c, g, v, φ_*'(c) v)} is a line
in the velocities; just after it, γ₊ = {(a, e, v, φ_*'(a) v)}.

* **Impact (Lemma 2).** The reset is linear in the velocities and maps (c, g, d, h) to
  (a, e, b, f), so it maps γ₋ onto γ₊: Δ(c, g, v, h v/d) = (a, e, b v/d, f v/d).
  ``lemma2`` measures the distance of Δ(γ₋) from γ₊ (round-off only).
* **Flow (Fig. 5).** Start the full dynamics on γ₊ at speed b + δ, integrate to the next
  strike and measure the distance of the pre-impact state x⁻(δ) from γ₋ (Euclidean, in
  the state space). Invariance of Z under the flow would make it zero for every δ; it is
  zero only at δ = 0 (``distance_curve``), and grows linearly in |δ| near it: the
  landing point's first derivative in δ has a component off γ₋ (``Invariance.slope``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit
from ..hybrid.integrate import Integrator
from ..models.base import Model
from ..errors import RefusedResult
from .vhc import CONFIRM, Cycle

__all__ = ["Invariance", "distance_curve", "gamma_minus", "gamma_plus", "lemma2", "line_distance"]


def gamma_plus(cycle: Cycle, v):
    """Points (a, e, v, φ_*'(a) v) of γ₊ = Z ∩ (post-impact set), φ_*'(a) = f/b (21)."""
    a, e, b, f = cycle.state
    v = np.atleast_1d(np.asarray(v, dtype=float))
    return np.stack([np.full_like(v, a), np.full_like(v, e), v, (f / b) * v], axis=-1)


def gamma_minus(model: Model, cycle: Cycle):
    """γ₋ as (point, direction): the pre-impact state (c, g, d, h) of the cycle and (0, 0, 1, h/d)."""
    from .vhc import VHCProblem, reset_relations

    prob = VHCProblem.of(model)
    p = model.make_params(cycle.params)
    a, _, b, _ = cycle.state
    _, q_minus, _, h, _ = reset_relations(prob, jnp.asarray(a), jnp.asarray(b), jnp.asarray(cycle.d), p)
    x = np.array([float(q_minus[0]), float(q_minus[1]), cycle.d, float(h)])
    return x, np.array([0.0, 0.0, 1.0, float(h) / cycle.d])


def line_distance(x, point, direction):
    """Euclidean distance of state(s) x from the line point + t·direction."""
    x = np.atleast_2d(x)
    u = direction / np.linalg.norm(direction)
    r = x - point
    return np.linalg.norm(r - np.outer(r @ u, u), axis=1)


def lemma2(model: Model, cycle: Cycle, speeds=None) -> float:
    """Largest distance of Δ(γ₋) from γ₊ over ``speeds`` (multiples of d): zero if Lemma 2 holds."""
    p = model.make_params(cycle.params)
    x_m, u_m = gamma_minus(model, cycle)
    speeds = np.linspace(0.5, 1.5, 11) if speeds is None else np.asarray(speeds, dtype=float)
    pts = x_m[None, :] + (speeds * cycle.d - x_m[2])[:, None] * u_m[None, :]
    reset = jax.jit(jax.vmap(lambda x: model.system.reset(x, p)))
    out = np.asarray(reset(jnp.asarray(pts)))
    g_p = gamma_plus(cycle, 1.0)[0]
    return float(np.max(line_distance(out, np.array([g_p[0], g_p[1], 0.0, 0.0]), np.array([0.0, 0.0, 1.0, g_p[3]]))))


def _landing_kernel(system, integ, X, p):
    from ..maps.stride import stride

    s = jax.vmap(lambda x: stride(system, x, p, integrator=integ))(X)
    return s.x_minus, s.time, s.status


@dataclass(frozen=True)
class Invariance:
    """The Fig. 5 experiment: start offsets δ along γ₊ and the landing distance from γ₋.

    ``offsets``: δ (rad/s) added to q̇1(0+) = b, the start (a, e, b + δ, φ_*'(a)(b + δ));
    ``distance``: of x⁻(δ) from γ₋; ``x_minus``, ``times``: the landing states and step
    times. ``slope``: distance/|δ| extrapolated to δ → 0 (nonzero: linear; zero and
    ``order`` ≈ 2: quadratic); ``order``: the log–log slope on the smallest offsets.
    ``lemma2``: distance of Δ(γ₋) from γ₊.
    """

    offsets: np.ndarray
    distance: np.ndarray
    x_minus: np.ndarray
    times: np.ndarray
    status: np.ndarray
    slope: float
    order: float
    lemma2: float

    @property
    def behaviour(self) -> str:
        return "linear" if abs(self.order - 1.0) < 0.25 else ("quadratic" if abs(self.order - 2.0) < 0.25 else
                                                                f"order {self.order:.2f}")

    def to_dict(self) -> dict:
        return {
            "offsets": self.offsets.tolist(), "distance": self.distance.tolist(),
            "x_minus": self.x_minus.tolist(), "step_times": self.times.tolist(), "status": self.status.tolist(),
            "slope_at_cycle": self.slope, "order_at_cycle": self.order, "behaviour": self.behaviour,
            "lemma2_distance": self.lemma2,
        }


def distance_curve(model: Model, cycle: Cycle, offsets=None, *, integrator: Integrator = CONFIRM) -> Invariance:
    """Run the Fig. 5 experiment: from γ₊ at q̇1 = b + δ to the next strike; distance from γ₋ per δ.

    The default offsets span ±20 % of |b| and include 0 and a geometric run down to 1e-6.
    Refused (``RefusedResult``) for a cycle that fails its own checks (``Cycle.defect``),
    and when fewer than two starts near the cycle reach the next strike (no order to fit).
    """
    why = cycle.defect()
    if why:
        raise RefusedResult(f"the invariance test needs a cycle of the model, and this one is not: {why}",
                            "take a cycle from the reduced search (`gaitcycle vhc`) that passed its checks")
    p = model.make_params(cycle.params)
    b = cycle.state[2]
    if offsets is None:
        small = np.geomspace(1e-6, 1e-2, 9) * abs(b)
        big = np.linspace(0.02, 0.2, 10) * abs(b)
        offsets = np.unique(np.concatenate([-big, -small, [0.0], small, big]))
    offsets = np.asarray(offsets, dtype=float)
    if offsets.ndim != 1 or not np.all(np.isfinite(offsets)):
        raise ValueError(f"offsets must be a 1-D array of finite numbers, got {offsets!r}")
    X = gamma_plus(cycle, b + offsets)
    xm, t, st = (np.asarray(v) for v in disk_jit(_landing_kernel, (model.system, integrator), (jnp.asarray(X), p)))
    x_m, u_m = gamma_minus(model, cycle)
    dist = np.where(st == 0, line_distance(xm, x_m, u_m), np.nan)
    nz = (offsets != 0) & np.isfinite(dist) & (np.abs(offsets) <= 1e-4 * abs(b) + 1e-300)
    if np.count_nonzero(nz) >= 2:
        lo, dl = np.log(np.abs(offsets[nz])), np.log(np.maximum(dist[nz], 1e-300))
        order = float(np.polyfit(lo, dl, 1)[0])
        slope = float(np.median(dist[nz] / np.abs(offsets[nz])))
    else:
        raise RefusedResult(
            f"only {int(np.count_nonzero(nz))} of the starts within 1e-4 |b| of the cycle reached the next strike; "
            "the distance's order at the cycle cannot be fitted", "check the cycle with `gaitcycle vhc`")
    return Invariance(offsets, dist, xm, t, st, slope, order, lemma2(model, cycle))
