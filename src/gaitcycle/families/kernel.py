"""Compiled kernels of continuation: the bordered Newton corrector and the tangent.

Unknowns u = (z, λ): section state z ∈ Rᵐ and the continued parameter λ. The branch
is the zero set of

    G(z, λ) = c(Pᵏ(ℓ(z, λ); λ), λ) − z,          G: Rᵐ⁺¹ → Rᵐ,

and the corrector solves the bordered system (Keller 1977)

    [ G_u ] du = −[ G(u)         ]
    [ cᵀ  ]       [ cᵀ(u − û)     ]

with û the predicted point and c the constraint row: c = W t (the weighted tangent,
pseudo-arclength) or c = e_λ (natural continuation). G_u = [G_z, G_λ] comes from one
``jacfwd`` over the m + 1 unknowns, through the integrator and the event times. The
tangent at the solution solves [G_u; (W t_ref)ᵀ] t = e_{m+1}, normalised in the W norm.

The number of strides k is a traced loop bound (``fori_loop``), so one compilation
serves every period of a cascade; ``kmax`` fixes the size of the per-stride buffers.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit, prefetch
from ..hybrid.integrate import StrideStatus
from ..hybrid.status import Status
from ..maps.stride import iterate

__all__ = ["CorrectorStatus", "Lens", "Point", "correct"]


class CorrectorStatus(Status):
    """Outcome of the bordered corrector; each member carries its message."""

    CONVERGED = 0, "converged"
    #: a stride from a corrector iterate did not end in a strike
    STRIDE_FAILED = 1, "a stride from a corrector iterate did not end in a strike"
    NOT_CONVERGED = 2, "the corrector did not converge"  #: the iteration limit was reached
    SINGULAR = 3, "the bordered matrix is singular"  #: the bordered matrix is singular or the step is not finite


class Lens(eqx.Module):
    """The continued leaf of the parameter pytree: a key, or a path of keys into nested dicts."""

    path: tuple = eqx.field(static=True)

    def get(self, p):
        for key in self.path:
            p = p[key]
        return p

    def set(self, p, value):
        def put(tree, keys):
            out = dict(tree)
            out[keys[0]] = value if len(keys) == 1 else put(tree[keys[0]], keys[1:])
            return out

        return put(p, self.path)

    @property
    def name(self) -> str:
        return ".".join(str(k) for k in self.path)


class Point(eqx.Module):
    """A corrected point: u, residual norm, G_u, tangent, status, and the k strides' data."""

    u: jax.Array
    residual: jax.Array
    J: jax.Array
    tangent: jax.Array
    iterations: jax.Array
    status: jax.Array
    stride_status: jax.Array
    states: jax.Array  # (kmax, n) post-impact states x_0 … x_{k-1}; NaN beyond k
    times: jax.Array  # (kmax,) step times; NaN beyond k


def _evaluate(system, section, lens, integ, kmax, u, p, k):
    def G(u):
        z, lam = u[:-1], u[-1]
        pl = lens.set(p, lam)
        x0 = section.lift(z, pl)
        it = iterate(system, x0, pl, k=k, integrator=integ, kmax=kmax)
        # a step time after the first failure is NaN (the failing stride keeps its own)
        i = jnp.arange(kmax)
        times = jnp.where((it.fell_at < 0) | (i <= it.fell_at), it.times, jnp.nan)
        status, states = it.status, it.states
        R = section.chart(it.x, pl) - z
        return R, (R, status, states, times)

    J, (R, status, states, times) = jax.jacfwd(G, has_aux=True)(u)
    return R, J, status, states, times


def _tangent(J, t_ref, w):
    m1 = J.shape[1]
    A = jnp.vstack([J, (w * t_ref)[None, :]])
    t = jnp.linalg.solve(A, jnp.zeros(m1).at[-1].set(1.0))
    return t / jnp.sqrt(jnp.sum(w * t * t))


def correct(system, section, lens, integ, kmax, u_pred, c, t_ref, w, p, k, tol, max_iter) -> Point:
    """Bordered Newton from ``u_pred`` with constraint row ``c``; see the module docstring.

    ``max_iter = 0`` evaluates at ``u_pred`` only. Every argument but the model
    structure (system, section, lens, integrator, kmax) is traced: one compiled program
    serves every point, parameter value, tolerance and iteration limit, and it is kept on
    disk (``_kernels.disk_jit``), so a later process neither traces nor compiles it.
    """
    out = disk_jit(_correct_kernel, (system, section, lens, integ, kmax), (u_pred, c, t_ref, w, p, k, tol, max_iter))
    return Point(*out)


def prefetch_correct(system, section, lens, integ, kmax, w, p) -> None:
    """Start compiling ``correct``'s program on the second core (``_kernels.prefetch``), for a
    caller that finds its first gait before it corrects. Only shapes count: ``w`` the
    weights (m + 1), ``p`` the parameters."""
    u = np.zeros(len(w))  # numpy placeholders: only shapes and dtypes count, and they run no program
    i = np.asarray(1, dtype=np.int32)
    prefetch(_correct_kernel, (system, section, lens, integ, kmax), (u, u, u, np.asarray(w, dtype=float), p, i, np.asarray(0.0), i))


def _correct_kernel(system, section, lens, integ, kmax, u_pred, c, t_ref, w, p, k, tol, max_iter):
    scale = lambda u: 1.0 + jnp.max(jnp.abs(u[:-1]))  # noqa: E731

    def ev(u):
        R, J, st, states, times = _evaluate(system, section, lens, integ, kmax, u, p, k)
        rn = jnp.linalg.norm(R)
        ok = (st == StrideStatus.STRIKE) & jnp.isfinite(rn) & jnp.all(jnp.isfinite(J))
        return R, J, st, states, times, rn, ok

    R, J, st, states, times, rn, ok = ev(u_pred)
    status0 = jnp.where(
        ~ok, CorrectorStatus.STRIDE_FAILED, jnp.where(rn <= tol * scale(u_pred), CorrectorStatus.CONVERGED, -1)
    )
    status0 = jnp.where((status0 < 0) & (max_iter <= 0), CorrectorStatus.NOT_CONVERGED, status0)

    def cond(carry):
        return carry[-1] < 0

    def body(carry):
        u, R, J, st, states, times, rn, dn_prev, it, _ = carry
        A = jnp.vstack([J, c[None, :]])
        b = jnp.concatenate([R, jnp.atleast_1d(jnp.dot(c, u - u_pred))])
        du = jnp.linalg.solve(A, -b)
        finite = jnp.all(jnp.isfinite(du))
        dn = jnp.where(finite, jnp.linalg.norm(du), jnp.inf)
        u_new = jnp.where(finite, u + du, u)
        R, J, st, states, times, rn, ok = ev(u_new)
        it = it + 1
        status = jnp.where(
            ~finite,
            CorrectorStatus.SINGULAR,
            jnp.where(
                ~ok,
                CorrectorStatus.STRIDE_FAILED,
                jnp.where(
                    # G carries the integrator's noise: once Newton stops contracting (|du| no longer halves)
                    # with the residual within 100 tol, the iterate sits on the noise floor: converged
                    (rn <= tol * scale(u_new)) | ((dn > 0.5 * dn_prev) & (rn <= 1e2 * tol * scale(u_new))),
                    CorrectorStatus.CONVERGED,
                    jnp.where(it >= max_iter, CorrectorStatus.NOT_CONVERGED, -1),
                ),
            ),
        )
        return u_new, R, J, st, states, times, rn, dn, it, status.astype(jnp.int32)

    init = (u_pred, R, J, st, states, times, rn, jnp.asarray(jnp.inf), jnp.asarray(0), status0.astype(jnp.int32))
    u, R, J, st, states, times, rn, _, it, status = jax.lax.while_loop(cond, body, init)
    t = _tangent(J, t_ref, w)
    return u, rn, J, t, it, status, st, states, times  # the fields of Point, in order
