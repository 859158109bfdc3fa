"""Section IV of Fridman, Aoustin & Plestan for the three-link biped ``models.torso3``.

* ``identify``: the unprinted torso inertia I3 and offset r3 (for a given leg inertia I)
  in one of two readings: ``"tq"`` fits the printed step time T = 0.2310 s and fixed
  point Q* = 2.4408 of the 1-D map (near-singular; ``gc.identify`` on the reduced map's
  quantities, Jacobian by forward-mode autodiff), ``"impact"`` fits the impact group J = q̇1(0)/q̇1(T) and q̇3(0)/q̇1(0) of the
  gait (``gc.identify``: least squares on gait quantities with exact Jacobians). ``reading_params`` gives
  the identified parameter sets; the default is ``("impact", 0.0406)``.
* ``delta_bound``: the lower bound on δ (39) over every physical model (docs/torso3.md):
  the printed δ = 0.8377 lies below it, so no model produces it.
* ``predict``: everything the 1-D map (35)–(39) gives, and the failure modes;
  ``assess``: every printed quantity recomputed for one reading, with its validity.
* ``table_one``: T^μ and Q* for μ = 1/m3 (Table I).
* ``decomposition``: the numerical reading of Theorem 1 (see ``decomposition``).
* ``closed_loop``: the full 3-DOF closed loop through the hybrid engine, with unilateral
  contact; ``closed_loop_basin``: its basin over a grid of q̇1(0) (the protocol is stated there).

    >>> from gaitcycle.theory import torso3 as th
    >>> r = th.predict()
    >>> round(r["step_time"], 4), round(r["Q_star"], 4)
    (0.4036, 1.3269)
    >>> round(th.delta_bound(th.params())["delta_min"], 4)
    0.8915
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import ComputationError, UsageError
from ..hybrid.integrate import Integrator
from ..cycles.solve import NewtonStatus, damped_newton
from ..maps.simulate import simulate_system as simulate

from ..models import torso3 as model
from ..models.base import Params

parts = model.parts  # the biped's zero dynamics, reference, reactions and unilateral system

__all__ = ["PRINTED", "TABLE_I", "READINGS", "LEG_INERTIAS", "assess", "closed_loop", "closed_loop_basin",
           "decomposition", "delta_bound", "delta_model", "equal_velocity_inertia", "printed_misprints", "delta_closed_form", "failure_modes", "identify", "params", "predict",
           "reading_params", "table_one"]

#: the numbers printed in Section IV.C
PRINTED = {
    "step_time": 0.2310,
    "Q_star": 2.4408,
    "qdot1_0": -1.5623,
    "qdot1_T": -1.8599,
    "qdot3_0": -0.8015,
    "delta": 0.8377,
    "basin": (-2.5534, -1.5492),
    "qdot2_0": -1.5623,  # printed as a second "q̇1(0) = −1.5623"; read as q̇2(0) (a copy error, docs)
    "I": 0.406,
}
#: the impact group: both depend only on the impact at the final configuration
J_PRINTED = PRINTED["qdot1_0"] / PRINTED["qdot1_T"]  # (34): 0.8400
QDOT3_RATIO_PRINTED = PRINTED["qdot3_0"] / PRINTED["qdot1_0"]  # 0.5130
#: the readings of the unprinted torso (I3, r3), and the two readings of the leg inertia I
READINGS = {
    "tq": "I3, r3 fitted to the printed step time T = 0.2310 s and fixed point Q* = 2.4408",
    "impact": "I3, r3 fitted to the printed impact group J = 1.5623/1.8599 and q̇3(0)/q̇1(0) = 0.8015/1.5623",
}
LEG_INERTIAS = (0.406, 0.0406)
DEFAULT_READING = ("impact", 0.0406)
#: Table I: μ = 1/m3, T^μ (s), Q* (1/s²)
TABLE_I = (
    (5e-6, 0.22842089, 2.882387),
    (5e-5, 0.22842138, 2.882187),
    (5e-4, 0.22842623, 2.880168),
    (5e-3, 0.22847908, 2.859961),
    (1e-2, 0.22854679, 2.837449),
)

_analyse = jax.jit(parts.zero_dynamics().analyse)


def params(overrides: Mapping[str, float] | None = None, **kw) -> Params:
    """Validated parameter pytree of ``models.torso3`` (defaults: the identified set)."""
    return model.make_params(overrides, **kw)


def _as_params(p: Mapping | None) -> Params:
    """``p`` as a ``Params`` of ``models.torso3`` (None: the defaults), without validating it.

    The analyses below are compiled programs of the parameter pytree, and a program is built
    per pytree structure: a plain dict and a ``Params`` with the same values are two programs
    (the closed loop's walk kernel took 40-80 s to compile for each). Every entry point reads
    its parameters through here, so one structure reaches the kernels whatever the caller
    passed. Values pass as they are (``Params.replace``): the families below explore values,
    such as m3 = 1/μ, that no user-facing check was written for."""
    if p is None:
        return params()
    if isinstance(p, Params) and p.model == model.name:
        return p
    return params().replace(**p)


def _numbers(d) -> dict:
    return {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in d.items()}


def predict(p: Mapping | None = None) -> dict:
    """The 1-D map's predictions (37)–(39), basin and failure data at parameters ``p``."""
    p = _as_params(p)
    return _numbers(_analyse(p))


def failure_modes(r: Mapping) -> dict:
    """The interval of q̇1(0) that converges to the gait and the failure at each end.

    Slow starts (|q̇1(0)| below √Q_min) fall back: σ² reaches zero before q1(T). Fast
    starts (|q̇1(0)| above √Q_max) lose contact: R_N reaches zero. The paper's text
    assigns them the other way round (Section IV.C). ``basin`` is [−√Q_max, −√Q_min]
    or None when empty; ``basin_bilateral`` ignores the contact (None = unbounded).
    """
    lo = max(r["Q_min"], r["Q_min_contact"])
    hi = r["Q_max"]
    slow = -float(np.sqrt(max(lo, 0.0)))
    fast = -float(np.sqrt(hi)) if np.isfinite(hi) else None
    modes = [
        {"mode": "falls back" if r["Q_min"] >= r["Q_min_contact"] else "loses contact",
         "end": "slow", "qdot1_0_above": slow, "at_q1": r["theta_fall_back"]},
        {"mode": "loses contact", "end": "fast", "qdot1_0_below": fast, "at_q1": r["theta_lift_off"]},
    ]
    basin = [fast if fast is not None else None, slow]
    empty = fast is not None and fast >= slow
    return {
        "basin": None if empty else basin,
        "basin_bilateral": [None, -float(np.sqrt(max(r["Q_min"], 0.0)))],
        "failure_modes": modes,
        "fixed_point_inside": bool(lo < r["Q_star"] < hi),
    }


def _targets(reading):
    if reading == "tq":
        return (PRINTED["step_time"], PRINTED["Q_star"]), (0.5, 0.27)
    if reading == "impact":
        return (J_PRINTED, QDOT3_RATIO_PRINTED), (0.25, 0.12)
    raise UsageError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}",
                     "tq: fit T and Q*; impact: fit J and qdot3(0)/qdot1(0)")


def _newton(residual, guess, tol: float, max_iter: int):
    """``cycles.solve.damped_newton`` on ``residual`` (Jacobian by jacfwd), ‖R‖ ≤ tol absolute,
    with the noise-floor step criterion; a trial with a non-finite residual (no step) is rejected."""

    def fn(v):
        R = residual(v)
        return R, jax.jacfwd(residual)(v), jnp.all(jnp.isfinite(R)), None

    run = lambda v0: damped_newton(fn, v0, tol=tol, max_iter=max_iter, relative=False, noise_floor=True)  # noqa: E731
    return jax.jit(run)(jnp.asarray(guess, dtype=float))


#: the impact group as gait quantities g(state, period, params) (``gc.identify``'s functions). On the
#: gait the reference's slopes at q1(T) are (1, 0), so the strike is the one from q̇⁻ ∝ (1, 1, 0) that
#: ``impact_ratios`` computes: J = q̇1(0)/q̇1(T) and q̇3(0)/q̇1(0) of the gait itself (the latter equal
#: to state[5]/state[3] to rounding).
IMPACT_QUANTITIES = {
    "J": lambda x, T, p: parts.impact_ratios(p)[2],
    "qdot3_ratio": lambda x, T, p: parts.impact_ratios(p)[1],
}


def identify(I: float, *, reading: str = "tq", targets=None, guess=None, base: Mapping | None = None,
             tol: float = 1e-12, max_iter: int = 30) -> dict:
    """(I3, r3) for leg inertia ``I`` in one reading of the printed numbers.

    ``reading="impact"``: J = q̇1⁺/q̇1⁻ and q̇3⁺/q̇1⁺ of the gait's strike (from q̇⁻ ∝ (1, 1, 0))
    equal ``targets`` (default 1.5623/1.8599 and 0.8015/1.5623). This is ``gc.identify`` on the
    full model's gait: least squares on the gait quantities ``IMPACT_QUANTITIES``, with exact
    Jacobians, the gait re-solved at each iterate (started at ``guess`` = (I3, r3)).

    ``reading="tq"``: step time and Q* of the 1-D map (37) equal ``targets`` (default the printed
    0.2310 s, 2.4408). These are quantities of the reduced map, computed by quadrature along the
    reference (``zero_dynamics().analyse``), not of a gait of the full closed loop: with I = 0.0406
    the fitted torso makes f_σ change sign along the step, so (31) is singular and the closed loop
    has no gait there for ``gc.identify`` to solve (docs/torso3.md). So this is ``gc.identify``
    on the reduced map's quantities (its ``reduced=``), the Jacobian by jacfwd through the quadrature.

    Raises ``ComputationError`` when the fit does not converge or lands outside I3 ≥ 0, r3 ≥ 0.
    """
    default_targets, default_guess = _targets(reading)
    targets = default_targets if targets is None else targets
    guess = default_guess if guess is None else guess
    p0 = params(base, I=I)
    from ..cycles.sensitivity import identify as fit_parameters

    start = {**p0.as_floats(), "I3": float(guess[0]), "r3": float(guess[1])}
    if reading == "impact":
        goal = {"J": float(targets[0]), "qdot3_ratio": float(targets[1])}
        how = {"functions": IMPACT_QUANTITIES}
    else:
        goal = {"step_time": float(targets[0]), "Q_star": float(targets[1])}
        how = {"reduced": lambda p: parts.zero_dynamics().analyse(p)}
    try:
        fit = fit_parameters(model, goal, ["I3", "r3"], params=start, tol=tol, max_nfev=max_iter, **how)
    except ComputationError as e:  # no gait (impact) or no step of the reference (tq) at the start or an iterate
        raise ComputationError(f"identify: nothing to fit for I = {I} in the {reading} reading: {e.reason}",
                               "try another guess, or parameters where the nominal gait exists") from None
    I3, r3 = fit.fitted["I3"], fit.fitted["r3"]
    residual = max(abs(fit.values[n] - goal[n]) for n in goal)
    if not (fit.success and residual <= 1e-10):
        raise ComputationError(f"identify: the fit did not converge for I = {I} (I3, r3 = {I3:g}, {r3:g}; "
                               f"largest residual {residual:.2e}; {fit.message})",
                               "the printed numbers admit no torso with I3 >= 0, r3 >= 0 here, or try another guess")
    return _identified(reading, I, p0, I3, r3, fit.nfev, residual)


def _identified(reading, I, p0, I3, r3, iterations, residual) -> dict:
    if I3 < 0 or r3 < 0:
        raise ComputationError(f"identify: no physical solution for I = {I}: I3 = {I3:g}, r3 = {r3:g}",
                               "the printed numbers admit no torso with I3 >= 0, r3 >= 0 here")
    a = predict(p0.replace(I3=I3, r3=r3))
    return {"reading": reading, "I": float(I), "I3": I3, "r3": r3, "iterations": iterations,
            "residual": residual, "f_sigma_min": a["f_sigma_min"],
            "f_sigma_ratio": a["f_sigma_min"] / a["f_sigma_0"], "regular": a["f_sigma_min"] > 0}


def reading_params(reading: str = DEFAULT_READING[0], I: float = DEFAULT_READING[1],
                   overrides: Mapping | None = None) -> dict:
    """Parameters of one reading: leg inertia ``I`` and the torso (I3, r3) identified for it.

    The four sets for I in ``LEG_INERTIAS`` at the printed parameters are stored in
    ``models.torso3.parts.identified`` (a test re-identifies them); another I, or ``overrides`` of
    parameters that enter the fit, are identified here (I3, r3 are then fitted again).
    """
    _targets(reading)
    I = float(I)
    key = (reading, I)
    # the stored sets hold for the printed parameters; the gains and the friction do not enter either fit
    if key in parts.identified and set(overrides or ()) <= {"kp", "kd", "friction"}:
        I3, r3 = parts.identified[key]
    else:
        r = identify(I, reading=reading, base=overrides)
        I3, r3 = r["I3"], r["r3"]
    return params(overrides, I=I, I3=I3, r3=r3)


# -- the δ bound of (39) ----------------------------------------------------------------------
def delta_closed_form(p: Mapping, *, hip_mass: float = 0.0) -> float:
    """δ of (39) for the strike from q̇⁻ ∝ (1, 1, 0) in closed form (docs/torso3.md):

    δ = |1 − 2 M L² sin² q1(0) / f_σ(T)|,
    f_σ(T) = 2 I + m d1² + m d2² + (m3 + m_h) L² + m3 r3 L cos(q3(0) + q1(0)),

    d1 = L − r and d2² = (L + r)² sin² q1(0) + (L − r)² cos² q1(0) the distances of the leg
    centres of mass from the stance foot, M = 2 m + m3 + m_h (``hip_mass`` m_h: a point
    mass at the hip, which ``models.torso3`` does not have)."""
    m, L, r, I = (float(p[k]) for k in ("m", "L", "r", "I"))
    m3, r3, th0, q30 = (float(p[k]) for k in ("m3", "r3", "q1_0", "q3_0"))
    s2, c2 = np.sin(th0) ** 2, np.cos(th0) ** 2
    M = 2 * m + m3 + hip_mass
    d2sq = (L + r) ** 2 * s2 + (L - r) ** 2 * c2
    f_T = 2 * I + m * (L - r) ** 2 + m * d2sq + (m3 + hip_mass) * L**2 + m3 * r3 * L * np.cos(q30 + th0)
    return float(abs(1.0 - 2.0 * M * L**2 * s2 / f_T))


def delta_model(p: Mapping):
    """δ (39) = |J f_σ(q1(0)) / f_σ(q1(T))| computed by the model (impact map and f_σ on the
    reference), without the quadrature. Pure in ``p``: vmap it over many models."""
    zd = parts.zero_dynamics()
    th0, thT = zd.bounds(p)
    J = zd.impact(p)[0]
    return jnp.abs(J * zd.point(th0, p)[0] / zd.point(thT, p)[0])


def delta_bound(p: Mapping) -> dict:
    """The smallest δ (39) any physical model with the printed m, m3, L, q1(0) can have.

    Over I ≥ 0, I3 ≥ 0, r3 ≥ 0 (torso centre of mass above the hip, |q3(0) + q1(0)| < π/2),
    leg centre of mass anywhere on the leg (0 ≤ r ≤ L) and any hip mass m_h ≥ 0:
    f_σ(T) ≥ m3 L² + 2 m L² sin² q1(0) (1 + cos² q1(0)) (I = r3 = 0, r = L cos² q1(0)), and

        δ ≥ 1 − 2 sin² q1(0) · max(1, M L² / min f_σ(T)),   M = 2 m + m3

    (a hip mass moves the ratio towards 1). ``delta_min_printed_r`` keeps the printed r.
    """
    m, L, r, m3, th0, q30 = (float(p[k]) for k in ("m", "L", "r", "m3", "q1_0", "q3_0"))
    if not abs(q30 + th0) < 0.5 * np.pi:
        raise UsageError(f"delta_bound: needs |q3_0 + q1_0| < pi/2, got {q30 + th0:g}",
                         "the torso term of f_sigma(T) is then not positive")
    s2, c2 = np.sin(th0) ** 2, np.cos(th0) ** 2
    M = 2 * m + m3
    f_min = m3 * L**2 + 2 * m * L**2 * s2 * (1 + c2)
    f_min_r = m3 * L**2 + m * ((L - r) ** 2 + (L + r) ** 2 * s2 + (L - r) ** 2 * c2)
    bound = lambda f: 1.0 - 2.0 * s2 * max(1.0, M * L**2 / f)  # noqa: E731
    return {"delta_min": float(bound(f_min)), "delta_min_printed_r": float(bound(f_min_r)),
            "f_sigma_T_min": float(f_min), "r_star": float(L * c2), "limit_heavy_hip": float(1.0 - 2.0 * s2),
            "printed_delta": PRINTED["delta"], "printed_possible": bool(PRINTED["delta"] >= bound(f_min))}


def table_one(p: Mapping | None = None, mus: Sequence[float] = tuple(r[0] for r in TABLE_I), *,
              scale_torso_inertia: bool = False) -> list[dict]:
    """T^μ and Q* for μ = 1/m3; the reference (29) is recomputed for each m3 (its slopes
    at q1(0) come from the impact map). I3 is kept fixed unless ``scale_torso_inertia``
    (then I3/m3 is kept, as for a torso of fixed shape)."""
    p = _as_params(p)
    rows = []
    for mu in mus:
        if not mu > 0:
            raise ValueError(f"table_one: mu = 1/m3 must be positive, got {mu!r}")
        q = p.replace(m3=1.0 / mu)
        if scale_torso_inertia:
            q = q.replace(I3=p["I3"] * (1.0 / mu) / p["m3"])
        a = predict(q)
        rows.append({"mu": float(mu), "m3": 1.0 / mu, "step_time": a["step_time"], "Q_star": a["Q_star"],
                     "slope": a["slope"], "delta": a["delta"], "f_sigma_min": a["f_sigma_min"],
                     "regular": a["f_sigma_min"] > 0})
    base = rows[0]
    for r in rows:
        r["dT"] = r["step_time"] - base["step_time"]
        r["dQ"] = r["Q_star"] - base["Q_star"]
    return rows


def decomposition(p: Mapping | None = None, mus: Sequence[float] = (1e-1, 5e-2, 2e-2, 1e-2, 5e-3, 1e-3, 1e-4),
                  *, scale_torso_inertia: bool = True) -> dict:
    """The numerical reading of Theorem 1 for the biped, μ = 1/m3.

    The paper's Section IV.B assigns A1–A2 to the "fast" hybrid zero dynamics (the
    1-D map with the outputs frozen at y = 0) and A3 to the "slow" output dynamics.
    Here: (21) the fast subsystem's periodic solution is the fixed point Q*(μ) with
    slope in (0, 1) (A1: non-zero, A2: below one); (26) the average of the output
    dynamics over that orbit, ÿ = −k_p y − k_d ẏ, has the equilibrium y = 0 with the
    eigenvalues of [[0, 1], [−k_p, −k_d]] (negative real parts, A3); and as μ → 0 the
    period and fixed point tend to the limit (m3 = ∞) with errors O(μ): the ratios
    (T^μ − T⁰)/μ and (Q*^μ − Q*⁰)/μ stay bounded and converge. T⁰, Q*⁰ come from
    Richardson extrapolation of μ = 1e-6 and 2e-6 (error O(μ²) ~ 1e-12). The family
    keeps I3/m3 (``scale_torso_inertia``): with I3 fixed, f_σ changes sign once m3 passes 50–100 kg
    and (31) is singular (rows carry ``regular``).
    """
    p = _as_params(p)
    ext = table_one(p, (2e-6, 1e-6), scale_torso_inertia=scale_torso_inertia)
    T0 = 2 * ext[1]["step_time"] - ext[0]["step_time"]
    Q0 = 2 * ext[1]["Q_star"] - ext[0]["Q_star"]
    rows = table_one(p, mus, scale_torso_inertia=scale_torso_inertia)
    for r in rows:
        r["T_err_over_mu"] = (r["step_time"] - T0) / r["mu"]
        r["Q_err_over_mu"] = (r["Q_star"] - Q0) / r["mu"]
        r["A1"] = r["slope"] != 0.0
        r["A2"] = 0.0 < r["slope"] < 1.0
    kp, kd = float(p["kp"]), float(p["kd"])
    eig = np.linalg.eigvals(np.array([[0.0, 1.0], [-kp, -kd]]))
    return {"T0": T0, "Q0": Q0, "rows": rows, "slow_eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
            "A3": bool(np.all(eig.real < 0))}


# -- the misprints, computed from the printed numbers ------------------------------------------
def printed_misprints() -> dict:
    """What the printed numbers themselves imply (no model): the checks behind the misprint rows.

    * ``m3_reference``: 1/μ of Table I's first row (the text says 20000 kg).
    * ``table_Q_slope``, ``table_T_slope``: least-squares slopes of Q* and T^μ in μ (text:
      "+ 4μ" and "μ/100").
    * ``extrapolated_T``, ``extrapolated_Q``: Table I extrapolated linearly to μ = 0.1 (m3 = 10 kg),
      against the printed gait T = 0.2310, Q* = 2.4408: the T/Q*/Table I group holds together.
    * ``I_bound``: the largest I of a leg whose mass lies on its segment, m r (L − r).
    * ``basin_slow_Q``: the printed slow end of the basin squared, against Q*.
    """
    mu, T, Q = (np.array(c) for c in zip(*TABLE_I))
    kQ, cQ = np.polyfit(mu, Q, 1)
    kT, cT = np.polyfit(mu, T, 1)
    p = params()
    return {"m3_reference": 1.0 / TABLE_I[0][0], "table_Q_slope": float(kQ), "table_T_slope": float(kT),
            "extrapolated_T": float(cT + 0.1 * kT), "extrapolated_Q": float(cQ + 0.1 * kQ),
            "extrapolated_T_last_two": float(T[-1] + (0.1 - mu[-1]) * (T[-1] - T[-2]) / (mu[-1] - mu[-2])),
            "extrapolated_Q_last_two": float(Q[-1] + (0.1 - mu[-1]) * (Q[-1] - Q[-2]) / (mu[-1] - mu[-2])),
            "I_bound": float(p["m"] * p["r"] * (p["L"] - p["r"])),
            "basin_slow_Q": PRINTED["basin"][1] ** 2}


def equal_velocity_inertia(guess=(0.07, 0.25, 0.12)) -> dict:
    """The leg inertia I for which a passive impact gives q̇2(0) = q̇1(0), as printed, with the
    torso (I3, r3) fitted to the impact group at the same time (Newton in (I, I3, r3))."""
    p0 = params()

    def residual(v):
        r2, r3, J = parts.impact_ratios(p0.replace(I=v[0], I3=v[1], r3=v[2]))
        return jnp.stack([J - J_PRINTED, r3 - QDOT3_RATIO_PRINTED, r2 - 1.0])

    sol = _newton(residual, guess, 1e-13, 30)
    if int(sol.status) != NewtonStatus.CONVERGED:
        raise ComputationError(f"equal_velocity_inertia: Newton did not converge "
                               f"({NewtonStatus(int(sol.status)).name.lower().replace('_', ' ')})", "try another guess")
    v = sol.u
    return {"I": float(v[0]), "I3": float(v[1]), "r3": float(v[2]), "residual": float(sol.residual)}


# -- every printed quantity for one reading ----------------------------------------------------
@jax.jit
def _nominal_forces(p):
    """(R_N, R_T) of the full closed loop at the quadrature nodes of the nominal step (on y = 0)."""
    zd = parts.zero_dynamics()
    a = zd.analyse(p)
    prof = zd.profile(p)
    v = zd.velocity(a["Q_star"], p, prof)
    coef = parts.reference_coefficients(p)

    def one(theta, thetadot):
        q, nu, _ = zd.config(theta, coef)
        x = jnp.concatenate([q, nu * thetadot])
        return parts.ground_reaction(x, p), parts.tangential_reaction(x, p)

    return jax.vmap(one)(prof["theta"], v)


def assess(p: Mapping | None = None, *, table: bool = True) -> dict:
    """Every printed quantity recomputed at parameters ``p``, and whether the reading is physical.

    ``valid`` needs all three: the zero dynamics regular with margin (min f_σ / f_σ(q1(0)) ≥ 0.1),
    a positive ground reaction along the whole nominal step, and a non-empty basin (1-D map)
    containing the fixed point."""
    p = _as_params(p)
    a = predict(p)
    fm = failure_modes(a)
    RN, RT = (np.asarray(v) for v in _nominal_forces(p))
    f_ratio = a["f_sigma_min"] / a["f_sigma_0"]
    positive = bool(a["R_N_min"] > 0 and RN.min() > 0)
    out = {
        "step_time": a["step_time"], "Q_star": a["Q_star"], "qdot1_0": a["qdot1_0"], "qdot1_T": a["qdot1_T"],
        "qdot2_0": a["qdot_0"][1], "qdot3_0": a["qdot_0"][2], "J": a["J"],
        "qdot3_ratio": a["qdot_0"][2] / a["qdot_0"][0], "slope": a["slope"], "delta": a["delta"],
        "delta_closed_form": delta_closed_form(p), "delta_bound": delta_bound(p)["delta_min"],
        "f_sigma_min": a["f_sigma_min"], "f_sigma_0": a["f_sigma_0"], "f_sigma_ratio": f_ratio,
        "R_N_min": a["R_N_min"], "theta_R_N_min": a["theta_R_N_min"],
        "friction_needed": float(np.max(np.abs(RT) / RN)) if positive else None,
        "basin": fm["basin"], "basin_bilateral": fm["basin_bilateral"], "failure_modes": fm["failure_modes"],
        "fixed_point_inside_basin": fm["fixed_point_inside"],
        "regular": f_ratio >= 0.1, "positive_reaction": positive,
        # the reactions along the nominal step, at the quadrature nodes (q1 from q1(0) to q1(T))
        "reaction_along_step": {"q1": np.asarray(parts.zero_dynamics().profile(p)["theta"]).tolist(),
                                "R_N": RN.tolist(), "R_T": RT.tolist()},
    }
    out["valid"] = bool(out["regular"] and positive and fm["basin"] is not None and fm["fixed_point_inside"])
    if table:
        out["table_one"] = table_one(p, scale_torso_inertia=True)
    return out


# -- the full closed loop ------------------------------------------------------------------------
START_PROTOCOLS = {
    "surface": "on the constraint surface: q(0) = (q1(0), -q1(0), q3(0)), qdot(0) = qdot1(0) (1, dq2ref/dq1, "
               "dq3ref/dq1) at q1(0)",
    "printed": "off the surface, as printed: q(0) = (q1(0), -q1(0), q3(0)), qdot(0) = qdot1(0) (1, 1, 0.8015/1.5623) "
               "(the paper's qdot2(0) = qdot1(0) and its qdot3(0)/qdot1(0))",
}


def start_state(qdot1_0: float, p: Mapping, start: str = "surface"):
    """Post-impact state with stance velocity ``qdot1_0`` under a ``START_PROTOCOLS`` rule."""
    th0 = float(p["q1_0"])
    if start == "surface":
        r2, r3, _ = (float(v) for v in parts.impact_ratios(p))
        ratios = (1.0, r2, r3)
    elif start == "printed":
        ratios = (1.0, PRINTED["qdot2_0"] / PRINTED["qdot1_0"], QDOT3_RATIO_PRINTED)
    else:
        raise UsageError(f"start must be one of {', '.join(START_PROTOCOLS)}, got {start!r}",
                         "surface: on the constraint; printed: the paper's initial velocity direction")
    return np.array([th0, -th0, float(p["q3_0"]), *(qdot1_0 * np.asarray(ratios))])


def _system(contact: str):
    if contact == "unilateral":
        return parts.system_unilateral
    if contact == "bilateral":
        return model.system
    raise UsageError(f"contact must be 'unilateral' or 'bilateral', got {contact!r}",
                     "unilateral: lift-off or slip ends the walk; bilateral: the foot is pinned")


@jax.jit
def _contact(x, p):
    return (parts.contact_violation(x, p), parts.ground_reaction(x, p),
            parts.tangential_reaction(x, p), parts.falls_back(x, p))


def _classify_end(x, p, unilateral: bool = True):
    """Why a step ended without a strike, from its end state: "lost contact" (the contact
    violation is at zero), "falls back" (q̇1 at zero) or "undecided" (neither: a solver failure)."""
    viol, RN, RT, qd1 = (float(v) for v in _contact(jnp.asarray(x), p))
    if unilateral and viol >= -1e-7 and qd1 < 0:
        # slip needs a clearly positive normal force; at R_N ≈ 0 the foot lifts off (the cone's tip)
        kind = "lift-off" if RN <= 1e-3 * float(parts.total_mass(p) * p["g"]) else "slip"
        return "lost contact", {"kind": kind, "R_N": RN, "R_T": RT}
    if qd1 >= -1e-7:
        return "falls back", {"R_N": RN, "R_T": RT}
    return "undecided", {"R_N": RN, "R_T": RT}


def closed_loop(qdot1_0: float, p: Mapping | None = None, *, steps: int = 12, perturb=None, start: str = "surface",
                contact: str = "unilateral", integrator: Integrator | None = None) -> dict:
    """Walk the full closed loop from q̇1(0) = ``qdot1_0`` (``start`` protocol, plus ``perturb``).

    ``contact="unilateral"`` (default): a negative normal force or friction beyond
    ``p["friction"]`` ends the walk as "lost contact" (also when it holds at the start of a
    step, right after a strike), with the time and the forces; ``"bilateral"``: the foot is
    pinned and only falling back ends it (R_N is reported). Returns the post-impact q̇1 of
    each step, step times, how it ended, the largest tracking error |y| and torque |Γ| and
    the smallest R_N in each step.
    """
    p = _as_params(p)
    x0 = start_state(qdot1_0, p, start)
    if perturb is not None:
        x0 = x0 + np.asarray(perturb, dtype=float)
    system = _system(contact)
    ended, failure = "walks", None
    if contact == "unilateral" and float(_contact(jnp.asarray(x0), p)[0]) > 0:
        walk = simulate(system, x0, p, 1, integrator=integrator or Integrator(), fall_text=model.fall_text)
        ended, failure = "lost contact", {"step": 0, "time": 0.0, **_classify_end(x0, p)[1]}
        walk = walk.truncated(0, fell_at=0, reason="stride 0: lost contact at the start")
    else:
        walk = simulate(system, x0, p, steps, integrator=integrator or Integrator(), fall_text=model.fall_text)
        if contact == "unilateral":
            # a strike can land the walker in a state that already violates the contact
            for i, xp in enumerate(walk.post_impact[1:], start=1):
                if float(_contact(jnp.asarray(xp), p)[0]) > 0:
                    ended = "lost contact"
                    failure = {"step": i, "time": float(walk.strike_times[i - 1]), **_classify_end(xp, p)[1]}
                    walk = walk.truncated(i, fell_at=i, reason=f"stride {i}: lost contact at the start (after the strike)")
                    break
        if failure is None and walk.fell:
            i = walk.fell_at
            x_end = walk.x[walk.stride_index == i][-1] if np.any(walk.stride_index == i) else walk.post_impact[-1]
            t_end = walk.t[walk.stride_index == i][-1] if np.any(walk.stride_index == i) else 0.0
            ended, info = _classify_end(x_end, p, contact == "unilateral")
            if "fell" not in walk.reason:
                info["status"] = walk.reason  # e.g. the solver stopped at the event: classified by the state
            failure = {"step": i, "time": float(t_end), **info}
            if ended == "lost contact":
                walk = dataclasses.replace(walk, reason=f"stride {i}: lost contact ({info['kind']}) at t = "
                                                        f"{float(t_end):.4f} s, R_N = {info['R_N']:.4g} N, "
                                                        f"R_T = {info['R_T']:.4g} N")
    errs, torques, reaction = _diagnostics(walk, p)
    return {
        "walk": walk,
        "qdot1_plus": walk.post_impact[:, 3],
        "step_times": np.diff(np.concatenate([[0.0], walk.strike_times])),
        "ended": ended,
        "failure": failure,
        "fell_back": ended == "falls back",
        "lost_contact": ended == "lost contact" if contact == "unilateral" else bool(np.any(reaction < 0)),
        "max_tracking_error": errs,
        "max_torque": torques,
        "min_reaction": reaction,
    }


def closed_loop_basin(p: Mapping | None = None, qdot1_grid: Sequence[float] | None = None, *, steps: int = 30,
                      start: str = "printed", contact: str = "unilateral", tol: float = 1e-2,
                      integrator: Integrator | None = None) -> dict:
    """The basin of q̇1(0) of the full closed loop (controller and 3 DOF), over a grid.

    Protocol (the paper prints none): each start is ``start_state(q̇1(0), p, start)``
    (``START_PROTOCOLS``; default "printed", off the constraint surface), walked by
    ``closed_loop`` for ``steps`` steps. A start *walks* when every step strikes with the
    contact kept and the last post-impact |q̇1 − q̇1*| < ``tol``; it *falls back* (q̇1
    reaches zero) or *loses contact* (R_N < 0 or |R_T| > μ_f R_N, ``contact="unilateral"``)
    at the first failure; otherwise it is *undecided*. Returns the label, the failure
    (step, time, forces) and the final q̇1 per start, and the interval of walking starts
    (its hull, with ``contiguous``).
    """
    p = _as_params(p)
    grid = np.round(np.arange(-3.0, -0.2 + 1e-9, 0.05), 10) if qdot1_grid is None else np.asarray(qdot1_grid, float)
    star = predict(p)["qdot1_0"]
    labels, fails, finals = [], [], []
    for v in grid:
        r = closed_loop(float(v), p, steps=steps, start=start, contact=contact, integrator=integrator)
        lab = r["ended"]
        if lab == "walks" and not abs(r["qdot1_plus"][-1] - star) < tol:
            lab = "undecided"
        labels.append(lab)
        fails.append(r["failure"])
        finals.append(float(r["qdot1_plus"][-1]))
    label = np.array(labels, dtype=object)
    walks = grid[label == "walks"]
    hull = [float(walks.min()), float(walks.max())] if walks.size else None
    contiguous = bool(walks.size and np.all(label[(grid >= walks.min()) & (grid <= walks.max())] == "walks"))
    return {"grid": grid.tolist(), "labels": labels, "failures": fails, "final_qdot1": finals, "basin": hull,
            "contiguous": contiguous, "counts": {k: int(np.sum(label == k)) for k in
                                                 ("walks", "falls back", "lost contact", "undecided")},
            "protocol": {"start": start, "rule": START_PROTOCOLS[start], "steps": steps, "tol": tol,
                         "contact": contact, "friction": float(p["friction"])},
            "qdot1_star": star}


@jax.jit
def _samples(xs, p):
    one = lambda x: (parts.tracking_outputs(x, p)[0], parts.control(x, p), parts.ground_reaction(x, p))  # noqa: E731
    return jax.vmap(one)(xs)


def _diagnostics(walk, p):
    """Per step: max |y|, max |Γ| and min R_N over the dense samples."""
    if walk.x.shape[0] == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    y, G, R = (np.asarray(a) for a in _samples(jnp.asarray(walk.x), p))
    idx = walk.stride_index
    steps = range(int(idx.max()) + 1)

    def per_step(a, fn):  # NaN for a step with a non-finite sample (a failed last stride), said explicitly
        return np.array([fn(a[idx == i]) if np.all(np.isfinite(a[idx == i])) else np.nan for i in steps])

    return per_step(np.abs(y), np.max), per_step(np.abs(G), np.max), per_step(R, np.min)
