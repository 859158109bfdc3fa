"""The exact simplest walker's gaits as γ → 0, against Theorem 5.1 and Garcia et al.'s asymptotics.

The exact cycle is followed from γ = 1e-2 down to 1e-8 by :func:`gaitcycle.find_gait`
at a geometric sequence of slopes, each started from the previous gait rescaled by the
leading-order law θ ∝ γ^{1/3} (1.3). Then, with δ = γ^{2/3},

    θ*/γ^{1/3} = Θ0 + Θ1 δ + ...,      θ̇*/γ^{1/3} = αΘ0 + (αΘ1 + c1) δ + ...,
    τ = τ0 + τ1 δ + τ2 δ² + ...,       multipliers → ρ and 1 + δ λ* + O(δ²)

(Garcia et al. 1998; Makarenkov Theorem 5.1 and A.2) are fitted as polynomials in δ over
the small-slope end of the branch. The expansions are in integer powers of δ because the
scaled map is analytic in δ (:mod:`.scaled_walker`).

    >>> from gaitcycle.theory.asymptotics import continue_to_zero, fit_asymptotics
    >>> b = continue_to_zero("long", [1e-4, 1e-5, 1e-6])
    >>> round(float(b.ratio[-1]), 6)
    0.970937
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from ..cycles.gait import GaitNotFound, find_gait
from ..cycles.newton import Newton
from ..hybrid.integrate import Integrator
from ..models import simplest

__all__ = [
    "AsymptoticBranch",
    "AsymptoticFit",
    "EXACT_INTEGRATOR",
    "EXACT_NEWTON",
    "NOISE_FLOOR",
    "continue_to_zero",
    "fit_asymptotics",
]

#: Angles are ~γ^{1/3} (2e-3 at γ = 1e-8): a relative tolerance, with atol far below it. At
#: rtol = 1e-13 the map error (~5e-11) over δ|λ*| leaves 3e-7 in θ*/γ^{1/3} at γ = 1e-8; at 1e-14, 1e-9.
EXACT_INTEGRATOR = Integrator(rtol=1e-14, atol=1e-17, max_steps=16384)
#: The multiplier near 1 is 1 + δλ* (1 − 3e-4 at γ = 1e-8), so the fixed point's error is the
#: residual over δ|λ*|: the residual must be small. Newton may stop just above this, at the
#: integrator's noise floor; such a gait is kept when its residual is below ``NOISE_FLOOR``.
EXACT_NEWTON = Newton(tol=2e-13)
NOISE_FLOOR = 1e-12


@dataclass(frozen=True)
class AsymptoticBranch:
    """Exact gaits of the simplest walker at ``slopes``: post-impact (θ, θ̇), step time, multipliers."""

    gait: str
    slopes: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    period: np.ndarray
    multipliers: np.ndarray  # (n, 2) complex, by decreasing modulus
    residual: np.ndarray

    @property
    def delta(self) -> np.ndarray:
        """δ = γ^{2/3} (1.3)."""
        return self.slopes ** (2.0 / 3.0)

    @property
    def ratio(self) -> np.ndarray:
        """θ*/γ^{1/3}, which tends to Θ0 = θ0 of Theorem 5.1."""
        return self.theta / self.slopes ** (1.0 / 3.0)

    @property
    def omega_ratio(self) -> np.ndarray:
        """θ̇*/γ^{1/3}, which tends to αΘ0."""
        return self.theta_dot / self.slopes ** (1.0 / 3.0)


def continue_to_zero(
    gait: str = "long",
    slopes=None,
    *,
    integrator: Integrator | None = None,
    newton: Newton | None = None,
) -> AsymptoticBranch:
    """Follow the exact ``gait`` ("long" or "short") of the simplest walker through decreasing ``slopes``.

    ``slopes`` default: 25 values from 1e-2 to 1e-8, geometric. The first gait comes from
    the model's catalogue, each next one from the previous rescaled by (γ/γ_prev)^{1/3}.
    Raises ``GaitNotFound`` if a step fails (a residual above ``NOISE_FLOOR``).
    """
    if gait not in ("long", "short"):
        raise ValueError(f"gait must be 'long' or 'short', got {gait!r}")
    slopes = np.geomspace(1e-2, 1e-8, 25) if slopes is None else np.asarray(slopes, dtype=float)
    if slopes.ndim != 1 or slopes.size < 1 or np.any(slopes <= 0):
        raise ValueError(f"slopes must be a non-empty 1-D sequence of positive values, got {slopes!r}")
    integ = integrator or EXACT_INTEGRATOR
    opts = newton or EXACT_NEWTON
    sec = simplest.section
    def accept(g):
        if not (g.converged or g.residual <= NOISE_FLOOR):
            raise GaitNotFound(f"at slope {g.params['slope']:g}: {g.reason}", "use a finer slope sequence", g)
        return g

    first = {"slope": float(slopes[0])}
    g = find_gait(simplest, gait=gait, params=first, integrator=integ, newton=opts, throw=False)
    if not g.converged:
        # Decided on results, not on the reason's text: Newton from the catalogue's guess, without
        # the catalogue's test of which gait it is, converges: find_gait refused that gait as another one
        guess = simplest.guess(gait, simplest.make_params(first))
        if find_gait(simplest, guess, params=first, integrator=integ, newton=opts, throw=False).converged:
            raise GaitNotFound(g.reason, "start from a smaller slope", g)
    gaits = [accept(g)]
    for prev, s in zip(slopes[:-1], slopes[1:]):
        p = simplest.make_params({"slope": float(s)})
        z = gaits[-1].section_state * (s / prev) ** (1.0 / 3.0)
        guess = np.asarray(sec.lift(jnp.asarray(z), p))
        gaits.append(accept(find_gait(simplest, guess, params={"slope": float(s)}, integrator=integ, newton=opts, throw=False)))
    return AsymptoticBranch(
        gait=gait,
        slopes=slopes,
        theta=np.array([g.section_state[0] for g in gaits]),
        theta_dot=np.array([g.section_state[1] for g in gaits]),
        period=np.array([g.period for g in gaits]),
        multipliers=np.stack([g.multipliers for g in gaits]),
        residual=np.array([g.residual for g in gaits]),
    )


@dataclass(frozen=True)
class AsymptoticFit:
    """Coefficients fitted on the branch, each with the change when the degree is raised by one.

    ``values[name]`` and ``spread[name]`` for Theta0, Theta1, alpha, c1, tau0, tau1, tau2,
    and, on the end of the branch where both multipliers are real, rho and lambda_star
    (the slope of (μ − 1)/δ as δ → 0). ``window``: the largest slope used.
    """

    gait: str
    values: dict
    spread: dict
    window: float
    degree: int
    points: int


def _poly(x, y, deg):
    V = np.vander(x, deg + 1, increasing=True)
    scale = np.max(np.abs(V), axis=0)
    c, *_ = np.linalg.lstsq(V / scale, y, rcond=None)
    return c / scale


def _coefficients(b: AsymptoticBranch, sel, deg):
    x = b.delta[sel]
    th = _poly(x, b.ratio[sel], deg)
    om = _poly(x, b.omega_ratio[sel], deg)
    tau = _poly(x, b.period[sel], deg)
    a = om[0] / th[0]
    out = {"Theta0": th[0], "Theta1": th[1], "alpha": a, "c1": om[1] - a * th[1], "tau0": tau[0], "tau1": tau[1], "tau2": tau[2]}
    mu = b.multipliers[sel]
    real = np.all(np.abs(mu.imag) == 0, axis=1)
    if np.count_nonzero(real) > deg:
        xr, mr = x[real], mu[real].real
        one = np.argmin(np.abs(mr - 1.0), axis=1)  # the multiplier that tends to 1
        near = mr[np.arange(len(mr)), one]
        other = mr[np.arange(len(mr)), 1 - one]
        out["rho"] = _poly(xr, other, deg)[0]
        out["lambda_star"] = _poly(xr, (near - 1.0) / xr, deg)[0]
    return out


def fit_asymptotics(branch: AsymptoticBranch, *, max_slope: float = 1e-3, degree: int = 4) -> AsymptoticFit:
    """Fit the expansions in δ = γ^{2/3} on the gaits with slope ≤ ``max_slope``."""
    sel = branch.slopes <= max_slope
    n = int(np.count_nonzero(sel))
    if n < degree + 3:
        raise ValueError(f"fit_asymptotics needs at least {degree + 3} gaits with slope <= {max_slope:g}, got {n}")
    lo = _coefficients(branch, sel, degree)
    hi = _coefficients(branch, sel, degree + 1)
    spread = {k: abs(hi[k] - lo[k]) for k in lo if k in hi}
    return AsymptoticFit(gait=branch.gait, values=lo, spread=spread, window=max_slope, degree=degree, points=n)
