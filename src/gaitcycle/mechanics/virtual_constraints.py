"""Virtual constraints: reference polynomials in the unactuated angle and a tracking controller.

Fridman, Aoustin & Plestan, Section IV.A. The actuated coordinates q_a = q[1:] are
driven as functions of the unactuated angle θ = q[0] (the stance leg q1),

    q_{i,ref}(θ) = a_{i0} + a_{i1} θ + a_{i2} θ² + a_{i3} θ³ + a_{i4} θ⁴      (29)

with the coefficients fixed by values and slopes at chosen θ (``polynomial``). The
outputs y = q_a − q_ref(θ) (30) are zeroed by input–output linearisation (the paper's
[13]): with M q̈ + c + G = B Γ and ÿ = J_h q̈ + κ, J_h = ∂y/∂q, κ = −q_ref''(θ) θ̇²,

    J_h M⁻¹ B Γ = v − J_h M⁻¹(−c − G) − κ,     v = −k_p y − k_d ẏ,

so that ÿ = v exactly and the surface y = ẏ = 0 is invariant under the flow.

    >>> import jax.numpy as jnp
    >>> a = polynomial([(-1.0, 1.0), (0.0, 0.0), (1.0, 1.0)], [(-1.0, -2.0), (1.0, 2.0)])
    >>> [round(float(c), 12) + 0.0 for c in a]      # θ² has these five conditions
    [0.0, 0.0, 1.0, 0.0, 0.0]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp

__all__ = ["polynomial", "polyval", "polyder", "outputs", "tracking_control"]


def polynomial(values: Sequence, slopes: Sequence = (), degree: int | None = None):
    """Coefficients (a_0, …, a_d), increasing order, with q(θ_j) = v_j and q'(θ_k) = s_k.

    ``values`` and ``slopes`` are sequences of pairs (θ, value); the degree defaults to
    the number of conditions minus one, so the linear system is square. Traceable.
    """
    n = len(values) + len(slopes)
    d = n - 1 if degree is None else degree
    if d + 1 != n:
        raise ValueError(f"polynomial: {n} conditions cannot fix the {d + 1} coefficients of degree {d}")
    k = jnp.arange(d + 1)
    rows, rhs = [], []
    for th, v in values:
        rows.append(jnp.asarray(th, dtype=float) ** k)
        rhs.append(jnp.asarray(v, dtype=float))
    for th, s in slopes:
        th = jnp.asarray(th, dtype=float)
        rows.append(jnp.where(k >= 1, k * th ** jnp.maximum(k - 1, 0), 0.0))
        rhs.append(jnp.asarray(s, dtype=float))
    return jnp.linalg.solve(jnp.stack(rows), jnp.stack(rhs))


def polyval(a, theta):
    """Σ a_k θ^k (increasing order, as in (29))."""
    return jnp.polyval(a[::-1], theta)


def polyder(a):
    """Coefficients of the derivative, same (increasing) order and length."""
    k = jnp.arange(1, a.shape[-1])
    return jnp.concatenate([a[..., 1:] * k, jnp.zeros_like(a[..., :1])], axis=-1)


def outputs(a, x):
    """(y, ẏ) = (q_a − q_ref(θ), q̇_a − q_ref'(θ) θ̇) for x = (q, q̇) and coefficient rows ``a``."""
    n = x.shape[0] // 2
    q, qd = x[:n], x[n:]
    ref = jax.vmap(polyval, (0, None))(a, q[0])
    dref = jax.vmap(polyval, (0, None))(polyder(a), q[0])
    return q[1:] - ref, qd[1:] - dref * qd[0]


def tracking_control(walker, coefficients: Callable) -> Callable:
    """Feedback Γ = control(x, p) making ÿ = −k_p y − k_d ẏ for y = q[1:] − q_ref(q[0]).

    ``coefficients(p) -> (n−1, d+1)`` holds the polynomials (29) of q_ref, one row per
    actuated coordinate; ``walker`` provides M, c, G and B (``walker.stance``); the
    gains are ``p["kp"]`` and ``p["kd"]``. Requires J_h M⁻¹ B invertible.
    """
    stance = walker.stance
    if stance.input_matrix is None:
        raise ValueError("tracking_control: the walker has no input_matrix B(q, p)")

    def control(x, p):
        n = x.shape[0] // 2
        q, qd = x[:n], x[n:]
        a = coefficients(p)
        da = polyder(a)
        ref, dref, ddref = (jax.vmap(polyval, (0, None))(c, q[0]) for c in (a, da, polyder(da)))
        y = q[1:] - ref
        yd = qd[1:] - dref * qd[0]
        M, f = stance.mass_and_forces(q, qd, p)  # M and c + G, by the walker's derivation
        B = stance.input_matrix(q, p)
        free = -f
        Jh = jnp.concatenate([-dref[:, None], jnp.eye(n - 1, dtype=x.dtype)], axis=1)
        kappa = -ddref * qd[0] ** 2  # d/dt(J_h) q̇
        v = -p["kp"] * y - p["kd"] * yd
        A = Jh @ jnp.linalg.solve(M, B)
        b = v - Jh @ jnp.linalg.solve(M, free) - kappa
        return jnp.linalg.solve(A, b)

    return control
