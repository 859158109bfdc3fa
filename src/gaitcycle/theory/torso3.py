"""Section IV of Fridman, Aoustin & Plestan for the three-link biped ``models.torso3``.

* ``identify``: the unprinted torso inertia I3 and offset r3 (for a given leg inertia I)
  from the printed step time T = 0.2310 s and fixed point Q* = 2.4408 (Newton on the
  two equations, Jacobian by forward-mode autodiff through the quadrature).
* ``predict``: everything the 1-D map (35)–(39) gives, and the failure modes.
* ``table_one``: T^μ and Q* for μ = 1/m3 (Table I).
* ``decomposition``: the numerical reading of Theorem 1 (see ``decomposition``).
* ``closed_loop``: the full 3-DOF closed loop through the hybrid engine.

    >>> from gaitcycle.theory import torso3 as th
    >>> r = th.predict()
    >>> round(r["step_time"], 4), round(r["Q_star"], 4)
    (0.231, 2.4408)
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.integrate import Integrator
from ..maps.simulate import simulate

model_mod = importlib.import_module("gaitcycle.models.torso3")  # the package binds ``torso3`` to the Model

__all__ = ["PRINTED", "TABLE_I", "closed_loop", "decomposition", "failure_modes", "identify", "params", "predict",
           "table_one"]

#: the numbers printed in Section IV.C
PRINTED = {
    "step_time": 0.2310,
    "Q_star": 2.4408,
    "qdot1_0": -1.5623,
    "qdot1_T": -1.8599,
    "qdot3_0": -0.8015,
    "delta": 0.8377,
    "basin": (-2.5534, -1.5492),
}
#: Table I: μ = 1/m3, T^μ (s), Q* (1/s²)
TABLE_I = (
    (5e-6, 0.22842089, 2.882387),
    (5e-5, 0.22842138, 2.882187),
    (5e-4, 0.22842623, 2.880168),
    (5e-3, 0.22847908, 2.859961),
    (1e-2, 0.22854679, 2.837449),
)

model = model_mod.model
_analyse = jax.jit(model_mod.zero_dynamics.analyse)


def params(overrides: Mapping[str, float] | None = None, **kw) -> dict:
    """Validated parameter pytree of ``models.torso3`` (defaults: the identified set)."""
    return model.make_params(overrides, **kw)


def _numbers(d) -> dict:
    return {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in d.items()}


def predict(p: Mapping | None = None) -> dict:
    """The 1-D map's predictions (37)–(39), basin and failure data at parameters ``p``."""
    p = params() if p is None else {k: jnp.asarray(v, dtype=float) for k, v in p.items()}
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


def identify(I: float, *, targets=(PRINTED["step_time"], PRINTED["Q_star"]), guess=(0.5, 0.27),
             base: Mapping | None = None, tol: float = 1e-12, max_iter: int = 30) -> dict:
    """(I3, r3) with step time and Q* equal to ``targets``, for leg inertia ``I``.

    Newton on the two equations in (I3, r3), Jacobian by jacfwd. Raises ValueError
    when it does not converge or lands outside I3 ≥ 0, r3 ≥ 0.
    """
    p0 = params(base, I=I)

    def residual(v):
        a = model_mod.zero_dynamics.analyse({**p0, "I3": v[0], "r3": v[1]})
        return jnp.stack([a["step_time"] - targets[0], a["Q_star"] - targets[1]])

    fun = jax.jit(lambda v: (residual(v), jax.jacfwd(residual)(v)))
    v = jnp.asarray(guess, dtype=float)
    for it in range(max_iter):
        R, Jm = fun(v)
        if not bool(jnp.all(jnp.isfinite(R))):
            raise ValueError(f"identify: the reference gait fails at I3, r3 = {np.asarray(v)} (no step)")
        if float(jnp.max(jnp.abs(R))) < tol:
            break
        step = jnp.linalg.solve(Jm, -R)
        lam = 1.0
        while lam > 1e-3:  # damped: keep the step finite
            R_new, _ = fun(v + lam * step)
            if bool(jnp.all(jnp.isfinite(R_new))) and float(jnp.linalg.norm(R_new)) < float(jnp.linalg.norm(R)):
                break
            lam /= 2
        v = v + lam * step
    else:
        raise ValueError(f"identify: Newton did not converge for I = {I} (last I3, r3 = {np.asarray(v)})")
    I3, r3 = float(v[0]), float(v[1])
    if I3 < 0 or r3 < 0:
        raise ValueError(f"identify: no physical solution for I = {I}: I3 = {I3:g}, r3 = {r3:g}")
    f_min = predict({**p0, "I3": I3, "r3": r3})["f_sigma_min"]
    return {"I": float(I), "I3": I3, "r3": r3, "iterations": it, "residual": float(jnp.max(jnp.abs(R))),
            "f_sigma_min": f_min, "regular": f_min > 0}


def table_one(p: Mapping | None = None, mus: Sequence[float] = tuple(r[0] for r in TABLE_I), *,
              scale_torso_inertia: bool = False) -> list[dict]:
    """T^μ and Q* for μ = 1/m3; the reference (29) is recomputed for each m3 (its slopes
    at q1(0) come from the impact map). I3 is kept fixed unless ``scale_torso_inertia``
    (then I3/m3 is kept, as for a torso of fixed shape)."""
    p = params() if p is None else dict(p)
    rows = []
    for mu in mus:
        if not mu > 0:
            raise ValueError(f"table_one: mu = 1/m3 must be positive, got {mu!r}")
        q = {**p, "m3": jnp.asarray(1.0 / mu)}
        if scale_torso_inertia:
            q["I3"] = p["I3"] * (1.0 / mu) / p["m3"]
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
    p = params() if p is None else dict(p)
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


def start_state(qdot1_0: float, p: Mapping):
    """Post-impact state on the constraint surface with stance velocity ``qdot1_0``."""
    a = predict(p)
    r = np.asarray(a["qdot_0"]) / a["qdot1_0"]
    th0 = float(p["q1_0"])
    return np.array([th0, -th0, float(p["q3_0"]), *(qdot1_0 * r)])


def closed_loop(qdot1_0: float, p: Mapping | None = None, *, steps: int = 12, perturb=None,
                integrator: Integrator | None = None) -> dict:
    """Walk the full closed loop from q̇1(0) = ``qdot1_0`` (on the constraint, plus ``perturb``).

    Returns the post-impact q̇1 of each step, step times, how it ended, the largest
    tracking error |y| and torque |Γ| in each step.
    """
    p = params() if p is None else dict(p)
    x0 = start_state(qdot1_0, p)
    if perturb is not None:
        x0 = x0 + np.asarray(perturb, dtype=float)
    walk = simulate(model.system, x0, p, steps, integrator=integrator or Integrator(), fall_text=model.fall_text)
    errs, torques, reaction = _diagnostics(walk, p)
    return {
        "walk": walk,
        "qdot1_plus": walk.post_impact[:, 3],
        "step_times": np.diff(np.concatenate([[0.0], walk.strike_times])),
        "fell_back": walk.fell,
        "lost_contact": bool(np.any(reaction < 0)),
        "max_tracking_error": errs,
        "max_torque": torques,
        "min_reaction": reaction,
    }


@jax.jit
def _samples(xs, p):
    one = lambda x: (model_mod.tracking_outputs(x, p)[0], model_mod.control(x, p), model_mod.ground_reaction(x, p))  # noqa: E731
    return jax.vmap(one)(xs)


def _diagnostics(walk, p):
    """Per step: max |y|, max |Γ| and min R_N over the dense samples."""
    if walk.x.shape[0] == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    y, G, R = (np.asarray(a) for a in _samples(jnp.asarray(walk.x), p))
    idx = walk.stride_index
    steps = range(int(idx.max()) + 1)
    return (np.array([np.abs(y[idx == i]).max() for i in steps]), np.array([np.abs(G[idx == i]).max() for i in steps]),
            np.array([R[idx == i].min() for i in steps]))
