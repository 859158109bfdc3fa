"""Hybrid zero dynamics of a planar walker on virtual constraints, and its 1-D Poincaré map.

Fridman, Aoustin & Plestan, (31)–(39). On the constraint surface q = q_c(θ) =
(θ, q_ref(θ)), q̇ = ν(θ) θ̇ with ν = ∂q_c/∂θ, the angular momentum about the stance
foot is σ = f_σ(θ) θ̇, f_σ = 1ᵀ M(q_c) ν (absolute angles: rotating every link by ε is a
rigid rotation about the foot, so σ = Σ ∂T/∂q̇ᵢ), and since the hip torques are
internal (1ᵀ B = 0), only gravity has a moment about the foot:

    σ̇ = −M g x_G(θ),   θ̇ = σ / f_σ(θ)                                        (31)
    dσ²/dθ = −2 M g x_G(θ) f_σ(θ)                                              (32)
    σ²(θ) = σ₀² + F(θ),   F(θ) = ∫_{θ₀}^{θ} −2 M g x_G f_σ ds                  (33)

The strike is linear in the velocities, θ̇⁺ = J θ̇⁻ (34), so with Q = θ̇(0)²,

    Q_{n+1} = P(Q_n) = J² [F(θ_T) + f_σ²(θ₀) Q_n] / f_σ²(θ_T)                  (35)–(36)
    Q* = F(θ_T) / (f_σ²(θ_T)/J² − f_σ²(θ₀))                                    (37)
    dP/dQ = J² f_σ²(θ₀)/f_σ²(θ_T) = (σ⁺/σ⁻)²                                    (38)
    δ = |σ⁺_{S2}| / |σ⁻_{S1}| = |J f_σ(θ₀)/f_σ(θ_T)|,   dP/dQ = δ²              (39)

The printed (36) has "g²" for 𝓘² = 1/J². F is computed by spectral (Chebyshev)
integration of (32) on [θ₀, θ_T], the step time T = ∫ f_σ/σ dθ by Clenshaw–Curtis on
the same nodes; both converge geometrically for these smooth integrands.

Failure modes, from the same quantities. (a) *Falls back*: σ² reaches zero before
θ_T, i.e. Q < Q_min = max_θ (−F(θ))/f_σ²(θ₀). (b) *Lift-off*: the vertical ground
reaction R_N = M (g + ÿ_G) on the stance foot reaches zero. Along the zero dynamics
θ̇² = (f_σ²(θ₀) Q + F)/f_σ² and θ̈ = (−M g x_G − f_σ' θ̇²)/f_σ, so R_N is affine in Q
and R_N ≥ 0 on the whole step gives Q ≤ Q_max. Since P is affine with slope in
(0, 1), every Q in [Q_min, Q_max] (with Q* inside) converges monotonically to Q*.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .virtual_constraints import polyder, polyval

__all__ = ["ZeroDynamics"]


def _chebyshev(N: int, fine: int):
    """Chebyshev nodes t_j = −cos(jπ/N), the values → primitive-coefficients matrix, the
    values → coefficients matrix and the basis T_k on a fine uniform grid (for extrema)."""
    t = -np.cos(np.pi * np.arange(N + 1) / N)
    to_coef = np.linalg.inv(np.polynomial.chebyshev.chebvander(t, N))
    integ = np.zeros((N + 2, N + 1))
    for k in range(N + 1):
        e = np.zeros(N + 1)
        e[k] = 1.0
        integ[:, k] = np.polynomial.chebyshev.chebint(e, lbnd=-1.0)
    grid = np.linspace(-1.0, 1.0, fine)
    basis = np.polynomial.chebyshev.chebvander(grid, N + 1)
    return t, integ @ to_coef, grid, basis @ (integ @ to_coef), basis[:, :-1] @ to_coef


def _parabolic_max(grid, values):
    """(max, argmax) of sampled values (−inf = excluded), refined by the parabola through the
    best node and its neighbours when all three are finite and the peak is interior."""
    n = grid.shape[0]
    i0 = jnp.argmax(values)
    i = jnp.clip(i0, 1, n - 2)
    y0, y1, y2 = values[i - 1], values[i], values[i + 1]
    ok = (i == i0) & jnp.isfinite(y0) & jnp.isfinite(y1) & jnp.isfinite(y2)
    y0, y1, y2 = (jnp.where(ok, v, 0.0) for v in (y0, y1, y2))
    den = y0 - 2.0 * y1 + y2
    ok = ok & (den < 0)
    off = jnp.where(ok, 0.5 * (y0 - y2) / jnp.where(ok, den, -1.0), 0.0)
    peak = y1 - 0.25 * (y0 - y2) * off
    best = values[i0]
    return jnp.where(ok, jnp.maximum(peak, best), best), jnp.where(ok, grid[i] + off * (grid[1] - grid[0]), grid[i0])


@dataclass(frozen=True, eq=False)
class ZeroDynamics:
    """The reduced model (31) of ``walker`` on polynomial virtual constraints.

    ``coefficients(p) -> (n−1, d+1)``: the rows of (29), q_a = Σ a_k θ^k with θ = q[0].
    ``com(q, p) -> (x_G, y_G)``: centre of mass with the stance foot at the origin;
    ``total_mass(p)``, ``gravity(p)``: M and g; ``bounds(p) -> (θ₀, θ_T)``: stance
    angle at the start and at the strike. ``nodes``: Chebyshev degree of the
    quadrature; ``fine``: grid size for the extrema of the failure bounds. Methods
    are pure in ``p`` (jit, vmap, jacfwd).
    """

    walker: object
    coefficients: Callable
    com: Callable
    total_mass: Callable
    gravity: Callable
    bounds: Callable
    nodes: int = 48
    fine: int = 2001

    def __post_init__(self):
        # concrete arrays even where the instance is first built while a function traces
        # (the torso biped's ``Model.guess``, compiled): kept, a trace's values would leak
        with jax.ensure_compile_time_eval():
            for name, v in zip(("t", "S", "grid", "fine_primitive", "fine_values"), _chebyshev(self.nodes, self.fine)):
                object.__setattr__(self, "_" + name, jnp.asarray(v))

    # -- geometry on the constraint ------------------------------------------------
    def config(self, theta, a):
        """q_c(θ), ν = ∂q_c/∂θ and ν' for coefficient rows ``a``."""
        da = polyder(a)
        rows = lambda c: jax.vmap(polyval, (0, None))(c, theta)  # noqa: E731
        one = jnp.ones((1,), dtype=jnp.result_type(theta, float))
        return (
            jnp.concatenate([theta * one, rows(a)]),
            jnp.concatenate([one, rows(da)]),
            jnp.concatenate([0.0 * one, rows(polyder(da))]),
        )

    def point(self, theta, p, a=None):
        """Reduced-model quantities at θ: f_σ, f_σ', x_G, y_G', y_G''."""
        a = self.coefficients(p) if a is None else a
        q, nu, dnu = self.config(theta, a)
        M, dM = jax.jvp(lambda q_: self.walker.mass_matrix(q_, p), (q,), (nu,))
        f_s = jnp.sum(M @ nu)  # σ = f_σ θ̇ (31)
        df_s = jnp.sum(dM @ nu + M @ dnu)
        yg = lambda s: self.com(self.config(s, a)[0], p)[1]  # noqa: E731
        dyg = lambda s: jax.jvp(yg, (s,), (jnp.ones_like(s),))[1]  # noqa: E731
        y1, y2 = jax.jvp(dyg, (theta,), (jnp.ones_like(theta),))
        return f_s, df_s, self.com(q, p)[0], y1, y2

    def _theta(self, t, p):
        th0, thT = self.bounds(p)
        return th0 + 0.5 * (thT - th0) * (t + 1.0)

    # -- the impact (34) -----------------------------------------------------------
    def impact(self, p, a=None):
        """(J, x⁺, I, v_rear) for the strike from the constraint at θ_T with θ̇⁻ = −1.

        x⁺ is the post-impact state, I the ground impulse on the new stance foot and
        v_rear the velocity of the foot that leaves the ground (both per unit |θ̇⁻|).
        """
        a = self.coefficients(p) if a is None else a
        _, thT = self.bounds(p)
        q, nu, _ = self.config(thT, a)
        x_minus = jnp.concatenate([q, -nu])
        x_plus = self.walker.reset()(x_minus, p)
        qdot_e, impulse = self.walker.impact(x_minus, p)
        n = self.walker.n
        return -x_plus[n], x_plus, impulse, qdot_e[n:]

    # -- the quadrature of (32)-(33) ---------------------------------------------------
    def profile(self, p):
        """Node values: θ, f_σ, f_σ', x_G, y_G', y_G'', F (33), and F's Chebyshev coefficients."""
        th0, thT = self.bounds(p)
        a = self.coefficients(p)
        thetas = self._theta(self._t, p)
        fs, dfs, xg, y1, y2 = jax.vmap(lambda th: self.point(th, p, a))(thetas)
        Mg = self.total_mass(p) * self.gravity(p)
        dF = 0.5 * (thT - th0) * (-2.0 * Mg * xg * fs)  # (32) in t
        k = jnp.arange(self._S.shape[0])
        F = jnp.cos(k[None, :] * jnp.arccos(jnp.clip(self._t, -1, 1))[:, None]) @ (self._S @ dF)
        return {"theta": thetas, "f_sigma": fs, "df_sigma": dfs, "x_G": xg, "dy_G": y1, "ddy_G": y2,
                "F": F, "dF": dF}

    def map(self, Q, p, prof=None):
        """P(Q) of (36)."""
        prof = self.profile(p) if prof is None else prof
        J = self.impact(p)[0]
        fs, F = prof["f_sigma"], prof["F"]
        return J**2 * (F[-1] + fs[0] ** 2 * Q) / fs[-1] ** 2

    def step_time(self, Q, p, prof=None):
        """T(Q) = ∫_{θ₀}^{θ_T} f_σ/σ dθ, σ = −√(f_σ²(θ₀) Q + F) (NaN if σ² ≤ 0 on the step)."""
        th0, thT = self.bounds(p)
        prof = self.profile(p) if prof is None else prof
        fs, F = prof["f_sigma"], prof["F"]
        s2 = fs[0] ** 2 * Q + F
        sig = -jnp.sqrt(jnp.where(s2 > 0, s2, jnp.nan))  # θ decreases and f_σ > 0, so σ < 0
        wts = jnp.sum(self._S, axis=0)  # Clenshaw–Curtis weights: the primitive at t = 1
        return 0.5 * (thT - th0) * jnp.sum(wts * fs / sig)

    def ground_reaction(self, Q, p, prof=None):
        """R_N at the nodes along the step with θ̇(0)² = Q: M (g + y_G'' θ̇² + y_G' θ̈)."""
        prof = self.profile(p) if prof is None else prof
        M, g = self.total_mass(p), self.gravity(p)
        fs = prof["f_sigma"]
        w = (fs[0] ** 2 * Q + prof["F"]) / fs**2  # θ̇²
        acc = (-M * g * prof["x_G"] - prof["df_sigma"] * w) / fs  # θ̈, from σ̇ = −M g x_G
        return M * (g + prof["ddy_G"] * w + prof["dy_G"] * acc)

    def velocity(self, Q, p, prof=None):
        """θ̇ at the nodes along the step with θ̇(0)² = Q."""
        prof = self.profile(p) if prof is None else prof
        fs = prof["f_sigma"]
        return -jnp.sqrt((fs[0] ** 2 * Q + prof["F"]) / fs**2)

    # -- everything at once --------------------------------------------------------
    def analyse(self, p):
        """Fixed point Q* (37), slope (38), δ (39), step time, velocities and the basin bounds."""
        th0, thT = self.bounds(p)
        prof = self.profile(p)
        fs, F = prof["f_sigma"], prof["F"]
        J, x_plus, impulse, v_rear = self.impact(p)
        f0, fT = fs[0], fs[-1]
        Q_star = F[-1] / (fT**2 / J**2 - f0**2)  # (37)
        slope = J**2 * f0**2 / fT**2  # (38)
        # (a) falls back: σ² = f0² Q + F(θ) > 0 on the whole step
        Ffine = self._fine_primitive @ prof["dF"]
        negF, t_back = _parabolic_max(self._grid, -Ffine)
        # (b) lift-off: R_N(θ; Q) = A(θ) + B(θ) Q ≥ 0 on the whole step
        A = self.ground_reaction(0.0, p, prof)
        B = self.ground_reaction(1.0, p, prof) - A
        Af, Bf = self._fine_values @ A, self._fine_values @ B
        safe = jnp.where(Bf == 0, 1.0, Bf)
        upper = jnp.where(Bf < 0, Af / safe, -jnp.inf)  # −(largest Q) allowed at θ where B < 0
        lower = jnp.where(Bf > 0, -Af / safe, -jnp.inf)  # smallest Q allowed at θ where B > 0
        negQmax, t_lift = _parabolic_max(self._grid, upper)
        Q_grf_min, _ = _parabolic_max(self._grid, lower)
        n = self.walker.n
        qd1_0 = -jnp.sqrt(Q_star)
        # the reaction along the nominal step, on the fine grid (Chebyshev interpolant of the nodes)
        R_nom = self._fine_values @ (A + B * Q_star)
        i_nom = jnp.argmin(R_nom)
        return {
            "Q_star": Q_star,
            "qdot1_0": qd1_0,
            "qdot1_T": qd1_0 / J,
            "qdot_0": qd1_0 * x_plus[n:] / x_plus[n],
            "J": J,
            "slope": slope,
            "delta": jnp.sqrt(slope),  # (39)
            "step_time": self.step_time(Q_star, p, prof),
            "Q_min": negF / f0**2,
            "theta_fall_back": self._theta(t_back, p),
            "Q_max": -negQmax,  # +inf: no lift-off at any speed
            "Q_min_contact": Q_grf_min,  # -inf: the reaction gives no lower bound
            "theta_lift_off": self._theta(t_lift, p),
            "f_sigma_min": jnp.min(fs),
            "f_sigma_0": f0,
            "f_sigma_T": fT,
            "R_N_min": R_nom[i_nom],  # the smallest vertical reaction along the nominal step
            "theta_R_N_min": self._theta(self._grid[i_nom], p),
            "F_T": F[-1],
            "impulse_normal": impulse[1],  # > 0: the ground pushes the new stance foot up
            "rear_foot_vy": v_rear[1],  # > 0: the old stance foot leaves the ground
        }
