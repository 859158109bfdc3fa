"""Theorem 5.1 applied to the simplest walker (Makarenkov, Sections 4-7), with the paper's printed values.

The map is the exact scaled stride map P(θ, ω, δ) of :mod:`.scaled_walker`, the family is
ξ(s) = (s, α(T)s) of (4.4) with T a root of (4.5) (T2 = 3.81209 for the long gait,
T1 = π for the short one), and every derivative is forward-mode autodiff through the
integrator and the strike time (:func:`gaitcycle.theory.melnikov.melnikov`). The
intermediate quantities of Sections 6-7 (the fixed-time derivatives (7.4), the strike
time derivatives (6.1), (7.2)) are obtained the same way from the flow at t = T with no
events, and their polynomial form in (θ, ω) is read off by least squares on sample
points (the form is exact: at δ = 0 the flow is linear, its δ-derivative is forced by
cubic terms).

    >>> from gaitcycle.theory.simplest_melnikov import analyse
    >>> r = analyse("long")
    >>> round(r.theta0, 6), round(r.rho, 5), r.stable
    (0.970956, 0.48626, True)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.integrate import Integrator
from . import scaled_walker as sw
from .._kernels import disk_jit, prefetch
from .melnikov import (
    Bifurcation,
    MelnikovAnalysis,
    first_order,
    melnikov,
    observable_jet,
    prefetch_family_point,
    prefetch_observable_jet,
)

__all__ = ["GARCIA", "INTEGRATOR", "NOTES", "PAPER", "WalkerMelnikov", "analyse", "paper_recipe_P_delta_z", "printed_unit", "table_rows"]

#: Tolerances for the scaled map: its fixed points and Jacobian agree with the closed
#: form (4.2) to about 1e-10 (the δ = 0 flow grows like e^t, e^{T2} ≈ 45).
INTEGRATOR = Integrator(rtol=1e-13, atol=1e-14)

#: Values printed in Makarenkov's Sections 4-7 (long gait, T = T2).
PAPER = {
    "T1": 3.14159,  # (4.6), π
    "T2": 3.81209,  # (4.6)
    "alpha": -1.0452,  # Section 6, (Θ, Θ̇)_t(T2, θ, α(T2)θ) = θ(−1.0452, −1)
    "graze": [-1.5339, 0.0339021, 1.5, 0.522601],  # after (4.6): coefficients of e^{−t}, e^t, cos t, sin t
    "X_t": [[22.6335, 22.6114], [22.6114, 22.6335]],  # Section 6: rows Θ_t, Θ_tt; columns θ, ω (as printed)
    "X_t_family": [-1.0452, -1.0],
    "X_z": [[22.6335, 22.6114], [22.6114, 22.6335]],
    "T_z_theta": [16.8032, 16.0765],  # θ T_(θ,ω)(θ, αθ, 0)
    "P_theta_omega": [[-5.07075, -5.8082], [5.8082, 6.55701]],  # (6.3)
    "rho": 0.48626,
    "Delta_delta": [0.0, -2.0],  # Δ_δ = (0, −2θ²ω): coefficient of θ²ω
    "h_T2": [-21.6335, -236.869, -717.864, -726.524, -246.471],  # (7.4): 1, ω³, ω²θ, ωθ², θ³
    "f_T2": [-11.7085, 669.091, 1793.6, 1582.73, 458.155],
    "hf_family": [[-21.6335, -0.871197], [-11.7085, -0.697524]],  # 1, θ³
    "T_delta_num": [0.940403, 34.0548, 96.2296, 90.4622, 28.3414],  # over (ω + d θ)
    "T_delta_den": 0.982912,
    "P_delta_family": [[5.85426, 0.348762], [-7.51458, 1.75673]],  # (7.1): rows P_δ components; 1, θ³
    "z": [-0.69131, -0.722559],
    "M": [1.38262, -1.51044],  # (5.6): 1, θ0³
    "theta0": 0.970956,
    "T_delta_z_num": [
        [-0.924333, 62.7568, 180.924, 173.941, 55.7142],
        [-0.940403, 68.1095, 196.648, 189.17, 60.575],
    ],  # over (ω + d θ)²
    "hdot_T2": [-22.6114, -717.864, -2163.65, -2175.14, -730.293],  # ḣ(T2)
    "hddot_T2": [-22.6335, -2163.65, -6503.87, -6518.19, -2178.91],  # ḧ(T2)
    "Delta_delta_z": [-4.0, -2.0],  # [[0, 0], [−4θω, −2θ²]]
    "P_delta_z_family": [[[218.645, -3.99563], [209.189, -4.82387]], [[-21.9105, -94.324], [-20.9629, -95.2869]]],
    "y": [15.6468, -16.3541],
    "stability_coefficient": -2.95323,
    "T_integrated": 3.81209,  # T(θ, ω, δ) → T2 (Section 4)
    "X_half": [0.0, 0.0],  # (4.7)
}

#: Garcia et al. (1998) asymptotic table, long gait (as quoted in the issue); short: Θ0 only.
GARCIA = {
    "long": {"Theta0": 0.970956, "Theta1": -0.270837, "alpha": -1.045203, "c1": 1.062895, "tau0": 3.812092, "tau1": 1.579129, "tau2": 0.932019},
    "short": {"Theta0": 0.943976, "tau0": np.pi},
}

_CUBIC = ("1", "w^3", "w^2 th", "w th^2", "th^3")


def walker_map(z, eps, args):
    """P(θ, ω, δ) (3.2) with the module's tight integrator; ``args`` unused."""
    return sw.scaled_map(z, eps, INTEGRATOR)


def walker_strike_time(z, eps, args):
    """T(θ, ω, δ) (3.4)."""
    return sw.strike_time(z, eps, INTEGRATOR)


def walker_family(s, args):
    """ξ(s) = (s, α s) (4.4), α = args["alpha"]."""
    return jnp.stack([s, args["alpha"] * s])


def _fixed_time_jet(z, t):
    """``_fixed_time_jet_kernel`` through the disk cache (a warm process does not trace it)."""
    return disk_jit(_fixed_time_jet_kernel, (), (jnp.asarray(z), jnp.asarray(t)))


def _closed_forms_kernel(ts, a, t_half, xi0):
    """``analyse``'s closed-form pieces as one compiled program (eagerly they ran some 130 small
    ones): Δ_δ and Δ_δ,(θ,ω) at (Θ, Θ̇) = (1, 1), the δ = 0 solution (4.2) from (1, α) on
    ``ts``, and from ξ(s0) at T/2."""

    def Dl(v):
        return sw.reset(jnp.array([v[0], v[1], 2 * v[0], 0.0]), {"delta": v[2]})[:2]

    one = jnp.array([1.0, 1.0, 0.0])
    return (jax.jacfwd(Dl)(one)[1, 2], jax.jacfwd(jax.jacfwd(Dl))(one)[1, 2, :2],
            sw.zero_delta_solution(ts, 1.0, a), sw.zero_delta_solution(t_half, xi0[0], xi0[1]))


def _prefetch_after_family(args) -> None:
    """The kernels ``analyse`` runs after the family's jets, built on the second core while
    those (the largest, second order through the stride) compile; ``args``: shapes only."""
    z, t = np.zeros(2), np.zeros(())  # placeholders: only shapes and dtypes count
    prefetch_observable_jet(walker_strike_time, z, args)
    prefetch(_fixed_time_jet_kernel, (), (z, t))
    prefetch(_closed_forms_kernel, (), (np.zeros(4001), t, t, z))
    prefetch(sw._closed_form_jacobian_kernel, (), (t, z))


def _fixed_time_jet_kernel(z, t):
    """At δ = 0 and fixed t: X = (Θ, Θ̇, Φ, Φ̇), Ẋ, and their first and second (z, δ) derivatives.

    ``t`` is passed as an array (traced): one program serves every time."""

    def both(v):
        p = {"delta": v[2]}
        x = sw.state_at(t, v[:2], v[2], INTEGRATOR)
        return jnp.concatenate([x, sw.flow(x, p)])

    v0 = jnp.concatenate([z, jnp.zeros(1)])

    def both_twice(u):  # traced once: the value is both the output and the aux
        b = both(u)
        return b, b

    def first(v):
        J, val = jax.jacfwd(both_twice, has_aux=True)(v)
        return J, (J, val)

    H, (J, val) = jax.jacfwd(first, has_aux=True)(v0)
    return val, J, H


def _cubic_basis(th, w):
    return np.stack([np.ones_like(th), w**3, w**2 * th, w * th**2, th**3], axis=-1)


_SAMPLES = np.array([[1.0, -1.0], [0.5, -0.8], [1.2, 0.3], [-0.7, 0.9], [0.3, 1.1], [1.1, -0.2], [-0.4, -0.6], [0.8, 0.7]])


@dataclass(frozen=True)
class WalkerMelnikov:
    """Theorem 5.1 for the simplest walker's family with period ``T``, and Sections 4-7's quantities.

    ``analysis``/``bifurcation``: the general checker's result and its zero s0 = θ0.
    ``quantities``: name -> computed value, keyed as :data:`PAPER`; ``fit_residual``: the
    largest least-squares residual of the polynomial forms (zero up to integration error).
    ``Theta1``, ``c1``, ``tau1``: first-order coefficients from Theorem A.1 (not a fit).
    """

    gait: str
    T: float
    T_integrated: float
    alpha: float
    analysis: MelnikovAnalysis
    bifurcation: Bifurcation
    closed_form_jacobian: np.ndarray
    quantities: dict = field(default_factory=dict)
    fit_residual: float = 0.0
    Theta1: float = float("nan")
    c1: float = float("nan")
    tau1: float = float("nan")

    @property
    def theta0(self) -> float:
        return self.bifurcation.s0

    @property
    def rho(self) -> float:
        return float(np.real(self.bifurcation.rho[0]))

    @property
    def lambda_star(self) -> float:
        return self.bifurcation.lambda_star

    @property
    def stable(self) -> bool:
        return self.bifurcation.stable

    @property
    def verdict(self) -> str:
        return self.bifurcation.verdict

    def to_dict(self) -> dict:
        """The JSON form of ``gaitcycle melnikov --json``."""
        b = self.bifurcation
        q = self.quantities
        return {
            "gait": self.gait,
            "T2" if self.gait == "long" else "T1": self.T,
            "T": self.T,
            "T_integrated": self.T_integrated,
            "alpha": self.alpha,
            "rho": self.rho,
            "P_theta_omega": b.point.jacobian.tolist(),
            "z": b.point.z.tolist(),
            "y": b.point.y.tolist(),
            "P_delta_family": np.asarray(q["P_delta_family"]).tolist(),
            "M": list(q["M"]),
            "theta0": self.theta0,
            "stability_coefficient": self.lambda_star,
            "stability_coefficient_unit_y": self.lambda_star / float(np.linalg.norm(b.point.y)),
            "conditions": b.conditions,
            "exists": b.exists,
            "stable": b.stable,
            "verdict": b.verdict,
            "first_order": {"Theta1": self.Theta1, "c1": self.c1, "tau1": self.tau1},
            "crossings": q.get("crossings", []),
            "paper": PAPER if self.gait == "long" else {},
            "notes": {k: v for k, v in NOTES.items() if v},
        }


def _coef_fit(values, th, w):
    B = _cubic_basis(th, w)
    c, *_ = np.linalg.lstsq(B, values, rcond=None)
    return c, float(np.max(np.abs(B @ c - values)))


def analyse(gait: str = "long", s_grid=(0.5, 1.0, 1.5)) -> WalkerMelnikov:
    """Theorem 5.1 and the Sections 4-7 quantities for the ``gait`` ("long": T2, "short": T1) family."""
    if gait not in ("long", "short"):
        raise ValueError(f"gait must be 'long' (T2) or 'short' (T1), got {gait!r}")
    # every kernel of the analysis is asked for first: the second core builds (or, warm, loads)
    # them while this one finds the periods (and imports scipy.optimize for it)
    shape = {"alpha": np.zeros(())}
    prefetch_family_point(walker_map, walker_family, shape)
    _prefetch_after_family(shape)
    T1, T2 = sw.period_roots()[:2]
    T = T2 if gait == "long" else T1
    a = float(sw.alpha(T))
    args = {"alpha": np.asarray(a)}
    res = melnikov(walker_map, walker_family, s_grid, args)
    if len(res.zeros) != 1:
        raise RuntimeError(f"expected one zero of the bifurcation function on {s_grid}, found {len(res.zeros)}")
    bif = res.zeros[0]
    w, tau1 = first_order(bif, args, walker_strike_time)
    Theta1 = float(w[0])
    c1 = float(w[1] - a * w[0])  # ω1 = α Θ1 + c1
    q: dict = {"T1": T1, "T2": T2, "alpha": a}
    resid = []
    # (4.7): h(t)/θ = Φ − 2Θ along ω = αθ, as c_- e^{−t} + c_+ e^t + c_c cos t + c_s sin t
    q["graze"] = [-0.75 * (1 - a), -0.75 * (1 + a), 1.5, -0.5 * a]
    # strike time and the mid-stance crossing from the integrated map at δ = 0
    s0 = bif.s0
    xi0 = np.array([s0, a * s0])
    T_int, g1 = observable_jet(walker_strike_time, jnp.asarray(xi0), args)  # one program: T and its gradient
    T_int, g1 = float(T_int), np.asarray(g1)
    # fixed-time jets at t = T: rows of `val` are (Θ, Θ̇, Φ, Φ̇, Θ̇, Θ̈, Φ̇, Φ̈)
    jets = [_fixed_time_jet(jnp.asarray(zz), jnp.asarray(float(T))) for zz in _SAMPLES]
    val = np.stack([np.asarray(j[0]) for j in jets])
    J = np.stack([np.asarray(j[1]) for j in jets])
    H = np.stack([np.asarray(j[2]) for j in jets])
    th, om = _SAMPLES[:, 0], _SAMPLES[:, 1]
    # Section 6: (Θ, Θ̇)_t = (Θ̇, Θ̈), linear in (θ, ω): rows Θ_t, Θ_tt; columns θ, ω
    q["X_t"] = J[0][4:6, :2].tolist()
    q["X_t_family"] = (J[0][4:6, :2] @ np.array([1.0, a])).tolist()
    q["X_z"] = J[0][0:2, :2].tolist()
    q["T_z_theta"] = (g1[:2] * s0).tolist()
    q["P_theta_omega"] = bif.point.jacobian.tolist()
    q["rho"] = float(np.real(bif.rho[0]))
    # Section 7.1: (h, f)(T) = δ-derivatives of (Θ, Φ) at fixed t = T, cubic in (θ, ω) (7.4)
    h_c, r1 = _coef_fit(J[:, 0, 2], th, om)
    f_c, r2 = _coef_fit(J[:, 2, 2], th, om)
    hd_c, r3 = _coef_fit(J[:, 4, 2], th, om)  # ḣ(T)
    hdd_c, r4 = _coef_fit(J[:, 5, 2], th, om)  # ḧ(T)
    resid += [r1, r2, r3, r4]
    fam = lambda c: [c[0], c[1] * a**3 + c[2] * a**2 + c[3] * a + c[4]]  # noqa: E731
    q["h_T2"], q["f_T2"], q["hdot_T2"], q["hddot_T2"] = (c.tolist() for c in (h_c, f_c, hd_c, hdd_c))
    q["hf_family"] = [fam(h_c), fam(f_c)]
    # (7.2) at fixed T: T_δ = −F_δ/F_t with F = Φ − 2Θ; F_t = k(ω + dθ)
    Ft = J[0][6, :2] - 2 * J[0][4, :2]  # gradient of the linear F_t(θ, ω)
    k, d = Ft[1], Ft[0] / Ft[1]
    Fd = J[:, 2, 2] - 2 * J[:, 0, 2]
    num_c, r5 = _coef_fit(-Fd / k, th, om)
    q["T_delta_num"], q["T_delta_den"] = num_c.tolist(), float(d)
    # Section 7.3: T_δ,(θ,ω) = (N_z D − N D_z)/D², numerator cubic
    Fd_z = H[:, 2, 2, :2] - 2 * H[:, 0, 2, :2]
    D = om + d * th
    N = -Fd / k
    N_z = -Fd_z / k
    D_z = np.array([d, 1.0])
    tdz = [_coef_fit(N_z[:, i] * D - N * D_z[i], th, om) for i in range(2)]
    q["T_delta_z_num"] = [c.tolist() for c, _ in tdz]
    resid += [r5] + [r for _, r in tdz]
    # Δ_δ and Δ_δ,(θ,ω) of (3.2)'s Δ(θ, ω, δ) = (−Θ⁻, c Θ̇⁻), at the pre-impact (Θ, Θ̇) = (1, 1);
    # (4.7)'s closed-form solution along the family on a grid of (0, T), and at T/2
    ts = np.linspace(1e-6, T - 1e-6, 4001)
    D_d, D_dz, X0, X_half = (np.asarray(v) for v in disk_jit(
        _closed_forms_kernel, (), (ts, np.asarray(a), np.asarray(T / 2), np.array([s0, a * s0]))))
    q["Delta_delta"] = [0.0, float(D_d)]
    q["Delta_delta_z"] = D_dz.tolist()
    # (7.1), (5.6), 7.3 on the family: P_δ = A + Bθ³, (P_δ)_z = (C + Dθ³)/θ, from two points
    p1 = res.points[0] if res.points[0].s != s0 else res.points[-1]
    s1 = p1.s
    V = np.array([[1.0, s0**3], [1.0, s1**3]])
    Pd = np.linalg.solve(V, np.stack([bif.point.P_eps, p1.P_eps]))  # rows: 1, θ³
    q["P_delta_family"] = Pd.T.tolist()
    q["z"] = bif.point.z.tolist()
    q["M"] = (Pd @ bif.point.z).tolist()
    q["theta0"] = s0
    Pdz = np.linalg.solve(V, np.stack([s0 * bif.point.P_eps_z, s1 * p1.P_eps_z]).reshape(2, 4)).reshape(2, 2, 2)
    q["P_delta_z_family"] = np.moveaxis(Pdz, 0, -1).tolist()  # [i][j] -> (C, D)
    q["y"] = bif.point.y.tolist()
    q["stability_coefficient"] = bif.lambda_star
    q["stability_coefficient_unit_y"] = bif.lambda_star / float(np.linalg.norm(bif.point.y))
    q["T_integrated"] = T_int
    # (4.7): the crossings of Φ − 2Θ on (0, T) along the family (closed form), and (Θ, Φ) there
    hs = X0[2] - 2 * X0[0]
    cross = ts[:-1][np.sign(hs[:-1]) != np.sign(hs[1:])]
    q["crossings"] = cross.tolist()
    q["X_half"] = X_half[[0, 2]].tolist()
    J_cf = sw.closed_form_jacobian(T, 1.0)[0]
    return WalkerMelnikov(
        gait=gait,
        T=T,
        T_integrated=T_int,
        alpha=a,
        analysis=res,
        bifurcation=bif,
        closed_form_jacobian=J_cf,
        quantities=q,
        fit_residual=float(max(resid)),
        Theta1=Theta1,
        c1=c1,
        tau1=float(tau1),
    )


def paper_recipe_P_delta_z(theta: float, T: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Section 7.3's formula for (P_δ)_(θ,ω)(θ, αθ, 0), assembled term by term, two ways.

        P_δz = Δ0[(X_tt T_z + X_tz) T_δ + X_t T_δz + X_δt T_z + X_δz] + Δ_δz [X_t T_z + X_z]

    with X = (Θ, Θ̇) at t = T2, all from autodiff. Returns ``(full, fixed_T2, as_printed)``: in
    ``full`` T_δz is the derivative of the true T_δ(θ, ω, 0) = −F_δ/F_t at t = T(θ, ω, 0); in
    ``fixed_T2`` it is, as the paper says, the derivative of the formula (7.2) at the fixed time
    T2, which drops d/dt(−F_δ/F_t)·T_z; ``as_printed`` also takes f̈(T2) = Φ_δtt for ḧ(T2) = Θ_δtt
    in the second row of X_δt. ``full`` equals the autodiff (P_δ)_z of the map; ``fixed_T2``
    reproduces the first row of the printed matrix, ``as_printed`` all of it.
    """
    T = sw.period_roots()[1] if T is None else T
    a = float(sw.alpha(T))
    z = np.array([theta, a * theta])
    val, J, H = (np.asarray(x) for x in _fixed_time_jet(jnp.asarray(z), jnp.asarray(float(T))))
    g = np.asarray(observable_jet(walker_strike_time, jnp.asarray(z), None)[1])
    T_z, T_d = g[:2], g[2]
    X_t = val[4:6]  # (Θ̇, Θ̈)
    X_tt = np.array([val[5], val[1]])  # (Θ̈, Θ⃛), Θ⃛ = Θ̇ at δ = 0
    X_tz, X_dt, X_z = J[4:6, :2], J[4:6, 2], J[0:2, :2]
    X_dz = H[0:2, 2, :2]
    pre = val[:2]  # (Θ, Θ̇)(τ) = (−θ, αθ): the pre-impact state
    D0 = np.diag([-1.0, 1.0])
    Dd_z = np.array([[0.0, 0.0], [-4.0 * pre[0] * pre[1], -2.0 * pre[0] ** 2]])
    F_t, F_tz = val[6] - 2 * val[4], J[6, :2] - 2 * J[4, :2]
    F_d, F_dz, F_dt = J[2, 2] - 2 * J[0, 2], H[2, 2, :2] - 2 * H[0, 2, :2], J[6, 2] - 2 * J[4, 2]
    F_tt = val[7] - 2 * val[5]  # Φ̈ − 2Θ̈
    Tdz_fixed = -(F_dz * F_t - F_d * F_tz) / F_t**2
    Tdz_full = Tdz_fixed - (F_dt * F_t - F_d * F_tt) / F_t**2 * T_z

    def assemble(Tdz, X_dt=X_dt):
        return D0 @ ((np.outer(X_tt, T_z) + X_tz) * T_d + np.outer(X_t, Tdz) + np.outer(X_dt, T_z) + X_dz) + Dd_z @ (
            np.outer(X_t, T_z) + X_z
        )

    f_dd = J[7, 2]  # f̈(T2) = Φ_δtt
    return assemble(Tdz_full), assemble(Tdz_fixed), assemble(Tdz_fixed, np.array([X_dt[0], f_dd]))


# Rows of the paper-vs-computed table: (key, where, label, note). The note documents a
# difference beyond rounding; "" means the printed digits are matched.
NOTES = {
    "X_t": "misprint: the printed rows Θ_t = 22.6114ω + 22.6335θ, Θ_tt = 22.6335ω + 22.6114θ swap θ and ω; "
    "Θ_t = Θ̇(T2) = θ sinh T2 + ω cosh T2 (sinh T2 = 22.6114, cosh T2 = 22.6335). The printed family value θ(−1.0452, −1) is that of the correct rows",
    "P_delta_family": "",
    "stability_coefficient": "the printed −2.95323 is z^T (P_δ)_z ŷ with ŷ = y/|y| a unit vector, not the y of (5.1) printed beside it "
    "(|y| = 22.634; −66.842/22.634 = −2.9532). With the printed z, y and (P_δ)_z matrix one gets −66.8 too. "
    "The sign, hence (5.9), is unaffected; the exact walker's multiplier 1 + δλ* confirms λ* = −66.84",
    "Delta_delta_T": "the printed '(Θ, Θ̇)_δ(τ) = (−θ, α(T2)θ)' is (Θ, Θ̇)(τ), the pre-impact state of (4.3), not a δ-derivative (that is (h, ḣ)(T2))",
    "eq_7_3": "misprints in (7.3): '+ (1/6)Θ' should be '+ (1/6)Θ³' (from δΘ³/6 in (2.1)) and the second '(Θ̇)²Φ' should be 'Θ²Φ' "
    "(from δΘ²Φ/2); the printed (7.4) polynomials are those of the correct equations",
    "P_delta_z_family": "the printed matrix agrees with ours along the family tangent xi' = (1, alpha) ((P_δ)_z xi' = 3θ²B with "
    "P_δ = A + Bθ³, the only direction that enters (5.7), (5.9)), but not transversally. Its first row is reproduced (to 2e-6) by "
    "assembling Section 7.3's formula with T_δ,(θ,ω) taken, as the paper says, by differentiating the fixed-T2 formula (7.2): that "
    "omits the term d/dt(−F_δ/F_t)·T_(θ,ω), non-zero off the family where T(θ, ω, 0) ≠ T2. If in addition the second "
    "component of (Θ, Θ̇)_δt(T2) is taken as f̈(T2) = Φ_δtt instead of ḧ(T2) = Θ_δtt (the printed ḧ polynomial is right), the "
    "whole printed matrix is reproduced to 2e-6 at every θ (paper_recipe_P_delta_z). The autodiff matrix agrees with central "
    "differences of P_δ to 3e-6",
    "T_integrated": "",
    "X_half": "",
    "eq_4_1": "misprint in (4.1): 'Φ̈ − Φ − Φ̇ = 0' should be 'Θ̈ − Φ − Φ̈ = 0', i.e. Φ̈ + Φ = Θ; (4.2) solves the correct one",
}


def table_rows(r: WalkerMelnikov) -> list[dict]:
    """Rows (quantity, paper, computed, max relative difference, note) for every printed number."""
    q = r.quantities
    rows = []
    labels = [
        ("T1", "(4.6) T1"),
        ("T2", "(4.6) T2"),
        ("alpha", "(4.4) α(T2)"),
        ("graze", "after (4.6): e^-t, e^t, cos, sin coefficients"),
        ("X_t", "Sec. 6 (Θ,Θ̇)_t(T2): rows Θ_t, Θ_tt; cols θ, ω"),
        ("X_t_family", "Sec. 6 (Θ,Θ̇)_t(T2, θ, αθ)/θ"),
        ("X_z", "Sec. 6 (Θ,Θ̇)_(θ,ω)(τ)"),
        ("T_z_theta", "(6.1) θ·T_(θ,ω)"),
        ("P_theta_omega", "(6.3) P_(θ,ω)"),
        ("rho", "Sec. 6 ρ"),
        ("Delta_delta", "Sec. 7.1 Δ_δ / θ²ω"),
        ("h_T2", "(7.4) h(T2): 1, ω³, ω²θ, ωθ², θ³"),
        ("f_T2", "(7.4) f(T2): 1, ω³, ω²θ, ωθ², θ³"),
        ("hf_family", "(7.4) (h, f)(T2) on family: 1, θ³"),
        ("T_delta_num", "(7.2) T_δ numerator: 1, ω³, ω²θ, ωθ², θ³"),
        ("T_delta_den", "(7.2) T_δ denominator ω + dθ: d"),
        ("P_delta_family", "(7.1) P_δ(θ, αθ, 0): 1, θ³"),
        ("z", "Sec. 7.2 z"),
        ("M", "(5.6) z^T P_δ: 1, θ0³"),
        ("theta0", "Sec. 7.2 θ0"),
        ("T_delta_z_num", "Sec. 7.3 T_δ(θ,ω) numerators over (ω + dθ)²"),
        ("hdot_T2", "Sec. 7.3 ḣ(T2)"),
        ("hddot_T2", "Sec. 7.3 ḧ(T2)"),
        ("Delta_delta_z", "Sec. 7.3 Δ_δ(θ,ω) row 2 / (θω, θ²)"),
        ("P_delta_z_family", "Sec. 7.3 θ·(P_δ)_(θ,ω): entries (1, θ³)"),
        ("y", "Sec. 7.4 y"),
        ("stability_coefficient", "Sec. 7.4 z^T (P_δ)_(θ,ω) y"),
        ("T_integrated", "(3.4) strike time of the integrated map at (θ0, αθ0, 0)"),
        ("X_half", "(4.7) (Θ, Φ)(T2/2), the only crossing in (0, T2)"),
    ]
    for key, label in labels:
        paper = np.asarray(PAPER[key], dtype=float)
        comp = np.asarray(q[key], dtype=float)
        if key in ("T_integrated", "X_half") and r.gait != "long":
            continue
        flat_p = np.atleast_1d(paper).ravel()
        flat_c = np.atleast_1d(comp).ravel()
        units = np.array([abs(c - p) / printed_unit(p) for p, c in zip(flat_p, flat_c)])
        worst = float(np.max(units))
        status = "match" if worst <= 0.5 + 1e-9 else ("last digit" if worst <= 1.5 else "differs")
        rows.append(
            {
                "key": key,
                "label": label,
                "paper": paper.tolist(),
                "computed": comp.tolist(),
                "last_digit_units": worst,
                "status": status,
                "note": NOTES.get(key, ""),
            }
        )
    return rows


def printed_unit(p: float) -> float:
    """One unit in the last printed decimal of ``p`` (as stored in PAPER)."""
    if p == 0.0:
        return 1e-9  # a printed exact zero: matched to 1e-9
    text = repr(float(p))
    if "e" in text:
        return 10.0 ** (int(text.split("e")[1]) - 6)
    dec = len(text.split(".")[1].rstrip("0")) if "." in text else 0
    return 10.0**-dec
