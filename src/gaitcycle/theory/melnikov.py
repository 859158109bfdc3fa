"""Bifurcation of isolated fixed points from a family of fixed points: Makarenkov's Theorem 5.1.

A map family P(z, ε) on Rᵐ whose unperturbed map P(·, 0) has a curve of fixed points
ξ(s) keeps, for small ε ≠ 0, only isolated fixed points near the zeros of the
bifurcation (Melnikov) function. With z, y the left and right eigenvectors of
P_z(ξ(s), 0) for the eigenvalue 1, normalised by zᵀy = 1 (5.1):

    M(s) = zᵀ P_ε(ξ(s), 0)                         necessary: M(s0) = 0            (5.6)
    λ* = zᵀ (P_ε)_z(ξ(s0), 0) y                    sufficient: λ* ≠ 0              (5.7)
    ρ = the other eigenvalues of P_z(ξ(s0), 0)     stable for small ε > 0 if |ρ| < 1 (5.8)
                                                   and λ* < 0                      (5.9)

when z does not depend on s (5.4). The multiplier of the bifurcated fixed point that is 1
at ε = 0 is 1 + ε λ* + o(ε) (Theorem A.2), the others tend to ρ. The first-order shift
z_ε = ξ(s0) + ε w + o(ε) of Theorem A.1 is returned by :func:`first_order`.

Every derivative is forward-mode autodiff of the user's ``P`` (for a walker, through the
integrator and the event time), nested to second order; nothing is symbolic. ``P`` is
``P(z, eps, args) -> z_next`` and ``xi`` is ``xi(s, args) -> z``, with ``args`` an explicit
pytree (module-level functions are compiled once and reused).

    >>> import jax.numpy as jnp
    >>> from gaitcycle.theory.melnikov import melnikov
    >>> def P(z, eps, args):  # at eps = 0 every point of the line z2 = 0 is fixed
    ...     return jnp.stack([z[0] + eps * (1.0 - z[0] ** 2), 0.5 * z[1] + eps * z[0]])
    >>> def xi(s, args):
    ...     return jnp.stack([s, 0.0 * s])
    >>> res = melnikov(P, xi, [-2.0, 0.0, 2.0])
    >>> [(round(b.s0, 12), b.stable) for b in res.zeros]
    [(-1.0, False), (1.0, True)]
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._kernels import disk_jit, keeps_on_disk, prefetch

__all__ = [
    "Bifurcation",
    "FamilyPoint",
    "MelnikovAnalysis",
    "family_point",
    "first_order",
    "melnikov",
    "observable_gradient",
    "observable_jet",
    "prefetch_family_point",
    "prefetch_observable_jet",
]


@dataclass(frozen=True)
class FamilyPoint:
    """Theorem 5.1's quantities at ξ(s), ε = 0.

    ``one``: the eigenvalue of P_z nearest 1; ``rho``: the others (an array);
    ``z``, ``y``: left and right eigenvectors for ``one`` with |z| = 1, zᵀy = 1 (5.1) and
    the sign fixed by zᵀξ'(s) > 0 (so y points along ξ'); ``z_tilde``, ``y_tilde``: the
    same for ρ when m = 2 (5.1)-(5.3). ``residual`` = |P(ξ(s), 0) − ξ(s)|;
    ``tangent_residual`` = |P_z ξ' − ξ'|; ``A4`` = max |zᵀ P_zz[y, ·]| (zero by (A.4)
    when z does not depend on s). ``bifurcation`` = M(s), ``dbifurcation`` = dM/ds =
    zᵀ (P_ε)_z ξ'(s) (z constant), ``coefficient`` = zᵀ (P_ε)_z y.
    """

    s: float
    xi: np.ndarray
    dxi: np.ndarray
    residual: float
    jacobian: np.ndarray
    one: float
    rho: np.ndarray
    z: np.ndarray
    y: np.ndarray
    z_tilde: np.ndarray | None
    y_tilde: np.ndarray | None
    tangent_residual: float
    P_eps: np.ndarray
    P_eps_z: np.ndarray
    P_zz: np.ndarray
    P_eps_eps: np.ndarray
    A4: float
    bifurcation: float
    dbifurcation: float
    coefficient: float


@dataclass(frozen=True)
class Bifurcation:
    """A zero s0 of M (5.6) and Theorem 5.1's verdict there.

    ``conditions`` holds "family" (ξ(s0) is a fixed point with eigenvalue 1), (5.4) (z
    independent of s), (5.6), (5.7), (5.8) and (5.9) as booleans; ``lambda_star`` = zᵀ(P_ε)_z y, so the multiplier near 1 is 1 + ε λ*.
    ``exists``: a fixed point bifurcates for small |ε| ((5.4) and (5.7)); ``stable``: it is
    asymptotically stable for small ε > 0 ((5.8) and (5.9) as well).
    """

    s0: float
    point: FamilyPoint
    conditions: dict[str, bool]
    exists: bool
    stable: bool
    verdict: str

    @property
    def lambda_star(self) -> float:
        return self.point.coefficient

    @property
    def rho(self) -> np.ndarray:
        return self.point.rho


@dataclass(frozen=True)
class MelnikovAnalysis:
    """The family sampled at ``points``, whether z is constant along it, and the zeros of M."""

    points: tuple[FamilyPoint, ...]
    z_variation: float
    z_constant: bool
    zeros: tuple[Bifurcation, ...] = field(default=())

    @property
    def verdict(self) -> str:
        if not self.zeros:
            return "M(s) has no sign change on the sampled range: no fixed point bifurcates there (5.6)"
        return "; ".join(f"s0 = {b.s0:.6g}: {b.verdict}" for b in self.zeros)


def _compiled(kernel, static: tuple, args: tuple):
    """``kernel(*static, *args)`` through ``disk_jit`` (a warm process neither traces nor
    compiles it) when the functions in ``static`` have a stable identity (module-level
    functions, closures over numbers), else through ``eqx.filter_jit`` in this process."""
    if keeps_on_disk(static, args):
        return disk_jit(kernel, static, args)
    return _filter_jitted(kernel)(*static, *args)


@functools.cache
def _filter_jitted(kernel):
    return eqx.filter_jit(kernel)


def _jet(P, xi, s, args):
    return _compiled(_jet_kernel, (P, xi), (s, args))


def _jet_kernel(P, xi, s, args):
    """ξ, ξ', and P with its first and second derivatives in (z, ε) at (ξ(s), 0)."""
    x0 = xi(s, args)
    dxi = jax.jacfwd(xi)(s, args)
    m = x0.shape[0]

    def G(v):
        return P(v[:m], v[m], args)

    def value_twice(u):  # P traced once: its value is both the output and the aux
        g = G(u)
        return g, g

    def first(v):
        J, val = jax.jacfwd(value_twice, has_aux=True)(v)
        return J, (J, val)

    v0 = jnp.concatenate([x0, jnp.zeros((1,), x0.dtype)])
    H, (J, val) = jax.jacfwd(first, has_aux=True)(v0)
    return x0, dxi, val, J, H


def prefetch_family_point(P: Callable, xi: Callable, args: Any = None) -> None:
    """Start building ``family_point``'s program (P with its first and second derivatives
    along the family, the largest of an analysis) on the second core (``_kernels.prefetch``),
    for a caller with other work to do first. A warm process loads it there, beside the
    caller's own imports: a warm ``gaitcycle melnikov`` went from 1.57 to 1.46 s."""
    static, a = (P, xi), (np.zeros(()), args)
    if keeps_on_disk(static, a):
        prefetch(_jet_kernel, static, a)


def _real_vec(v):
    v = np.asarray(v)
    k = np.argmax(np.abs(v))
    v = v * np.exp(-1j * np.angle(v[k]))  # remove the arbitrary complex phase
    return np.real(v)


def family_point(P: Callable, xi: Callable, s: float, args: Any = None) -> FamilyPoint:
    """Theorem 5.1's quantities at one point ξ(s) of the family (see :class:`FamilyPoint`)."""
    x0, dxi, val, J_full, H = (np.asarray(a) for a in _jet(P, xi, np.asarray(float(s)), args))
    m = x0.shape[0]
    J = J_full[:, :m]
    P_eps = J_full[:, m]
    P_zz = H[:, :m, :m]
    P_eps_z = H[:, m, :m]
    P_eps_eps = H[:, m, m]
    w, V = np.linalg.eig(J)
    i1 = int(np.argmin(np.abs(w - 1.0)))
    wl, U = np.linalg.eig(J.T)
    j1 = int(np.argmin(np.abs(wl - 1.0)))
    z = _real_vec(U[:, j1])
    z = z / np.linalg.norm(z)
    if np.dot(z, dxi) < 0:
        z = -z
    y = _real_vec(V[:, i1])
    y = y / np.dot(z, y)  # (5.1)
    rho = np.delete(w, i1)
    if np.all(np.abs(np.imag(rho)) == 0):
        rho = np.real(rho)
    z_t = y_t = None
    if m == 2:
        z_t = _real_vec(U[:, 1 - j1])
        z_t = z_t / np.linalg.norm(z_t)
        y_t = _real_vec(V[:, 1 - i1])
        if np.dot(z_t, y_t) < 0:
            z_t = -z_t
        y_t = y_t / np.dot(z_t, y_t)  # (5.1)
    A4 = float(np.max(np.abs(np.einsum("i,ijk,j->k", z, P_zz, y))))
    return FamilyPoint(
        s=float(s),
        xi=x0,
        dxi=dxi,
        residual=float(np.linalg.norm(val - x0)),
        jacobian=J,
        one=float(np.real(w[i1])),
        rho=rho,
        z=z,
        y=y,
        z_tilde=z_t,
        y_tilde=y_t,
        tangent_residual=float(np.linalg.norm(J @ dxi - dxi)),
        P_eps=P_eps,
        P_eps_z=P_eps_z,
        P_zz=P_zz,
        P_eps_eps=P_eps_eps,
        A4=A4,
        bifurcation=float(z @ P_eps),
        dbifurcation=float(z @ P_eps_z @ dxi),
        coefficient=float(z @ P_eps_z @ y),
    )


def _verdict(pt: FamilyPoint, z_constant: bool, rel_tol: float) -> Bifurcation:
    scale = np.linalg.norm(pt.z) * np.linalg.norm(pt.P_eps_z) * np.linalg.norm(pt.y)
    lam = pt.coefficient
    rho_max = float(np.max(np.abs(pt.rho))) if pt.rho.size else 0.0
    cond = {
        "family": bool(abs(pt.one - 1.0) <= 1e3 * rel_tol and pt.residual <= 1e3 * rel_tol * max(1.0, np.linalg.norm(pt.xi))),
        "5.4": bool(z_constant),
        "5.6": bool(abs(pt.bifurcation) <= 1e3 * rel_tol * max(1.0, np.linalg.norm(pt.P_eps))),
        "5.7": bool(abs(lam) > rel_tol * scale),
        "5.8": bool(rho_max < 1.0),
        "5.9": bool(lam < 0 and abs(lam) > rel_tol * scale),
    }
    exists = cond["family"] and cond["5.4"] and cond["5.6"] and cond["5.7"]
    stable = exists and cond["5.8"] and cond["5.9"]
    if not cond["family"]:
        text = f"xi(s0) is not a fixed point of P(., 0) with multiplier 1 (residual {pt.residual:.2g}, eigenvalue {pt.one:.8g}): not a family"
    elif not cond["5.4"]:
        text = "z depends on s, (5.4) fails: Theorem 5.1 does not apply"
    elif not cond["5.7"]:
        text = "z^T (P_eps)_z y = 0, (5.7) fails: degenerate, Theorem 5.1 decides nothing"
    elif stable:
        text = f"a fixed point bifurcates and is asymptotically stable for small eps > 0 (|rho| = {rho_max:.6g} < 1, lambda* = {lam:.6g} < 0)"
    else:
        why = []
        if not cond["5.8"]:
            why.append(f"|rho| = {rho_max:.6g} >= 1, (5.8) fails")
        if not cond["5.9"]:
            why.append(f"lambda* = {lam:.6g} > 0, so the multiplier 1 + eps lambda* > 1, (5.9) fails")
        text = "a fixed point bifurcates but is unstable for small eps > 0: " + "; ".join(why)
    return Bifurcation(s0=pt.s, point=pt, conditions=cond, exists=exists, stable=stable, verdict=text)


def melnikov(
    P: Callable,
    xi: Callable,
    s_grid: Sequence[float],
    args: Any = None,
    *,
    z_tol: float = 1e-7,
    rel_tol: float = 1e-9,
) -> MelnikovAnalysis:
    """Check Theorem 5.1 for the map family ``P(z, eps, args)`` along ``xi(s, args)``.

    The family is sampled at ``s_grid``; z must agree between samples to ``z_tol`` for
    (5.4). Every sign change of M between neighbouring samples is refined to a zero s0
    by Brent's method, and Theorem 5.1's verdict is given there.
    """
    from scipy.optimize import brentq

    s_grid = [float(s) for s in s_grid]
    if len(s_grid) < 2 or any(b <= a for a, b in zip(s_grid[:-1], s_grid[1:])):
        raise ValueError(f"s_grid must hold at least two increasing values, got {s_grid!r}")
    pts = tuple(family_point(P, xi, s, args) for s in s_grid)
    zs = np.stack([p.z for p in pts])
    z_var = float(np.max(np.linalg.norm(zs - zs[0], axis=1)))
    z_const = z_var <= z_tol
    zeros = []
    M = lambda s: family_point(P, xi, s, args).bifurcation  # noqa: E731
    for a, b in zip(pts[:-1], pts[1:]):
        if a.bifurcation == 0.0:
            zeros.append(a)
        elif a.bifurcation * b.bifurcation < 0:
            s0 = brentq(M, a.s, b.s, xtol=1e-14, rtol=4 * np.finfo(float).eps)
            zeros.append(family_point(P, xi, s0, args))
    if pts[-1].bifurcation == 0.0:
        zeros.append(pts[-1])
    return MelnikovAnalysis(
        points=pts,
        z_variation=z_var,
        z_constant=bool(z_const),
        zeros=tuple(_verdict(pt, z_const, rel_tol) for pt in zeros),
    )


def observable_jet(observable: Callable, x0, args: Any = None):
    """``(value, gradient)`` of ``observable(z, eps, args)`` at (x0, 0), the gradient in (z, eps)
    by forward mode: one compiled program gives both."""
    return _compiled(_observable_jet_kernel, (observable,), (jnp.asarray(x0), args))


def _observable_jet_kernel(observable, x0, args):
    m = x0.shape[0]

    def value_twice(v):
        val = observable(v[:m], v[m], args)
        return val, val

    g, val = jax.jacfwd(value_twice, has_aux=True)(jnp.concatenate([x0, jnp.zeros((1,), x0.dtype)]))
    return val, g


def prefetch_observable_jet(observable: Callable, x0, args: Any = None) -> None:
    """Start compiling ``observable_jet``'s program for ``x0``'s shape on the second core
    (``_kernels.prefetch``), for a caller that needs it after other work."""
    static, a = (observable,), (np.asarray(x0, dtype=float), args)
    if keeps_on_disk(static, a):
        prefetch(_observable_jet_kernel, static, a)


def observable_gradient(observable: Callable, x0, args: Any = None):
    """Gradient of ``observable(z, eps, args)`` in (z, eps) at (x0, 0), by forward mode
    (the program of ``observable_jet``)."""
    return observable_jet(observable, x0, args)[1]


def first_order(bif: Bifurcation, args: Any = None, observable: Callable | None = None):
    """The first-order shift w of the bifurcated fixed point, z_ε = ξ(s0) + ε w + o(ε) (Theorem A.1).

    w = h + c y, where (P_z − I) h = −P_ε with zᵀh = 0, and the ε² terms projected on z
    fix c: c zᵀ(P_ε)_z y = −zᵀ(½ P_zz[h, h] + (P_ε)_z h + ½ P_εε) (by (A.4) the terms in
    c² and c·h vanish). With ``observable(z, eps, args) -> scalar`` also returns its
    first-order change d/dε observable(z_ε, ε) at ε = 0. Returns ``(w, d_observable)``.
    """
    if not bif.exists:
        raise ValueError(f"first_order: no fixed point bifurcates at s0 = {bif.s0:g} ({bif.verdict})")
    pt = bif.point
    m = pt.xi.shape[0]
    A = pt.jacobian - np.eye(m)
    h = np.linalg.lstsq(A, -pt.P_eps, rcond=None)[0]
    h = h - np.dot(pt.z, h) * pt.y  # Π h = 0
    rhs = 0.5 * np.einsum("i,ijk,j,k->", pt.z, pt.P_zz, h, h) + pt.z @ pt.P_eps_z @ h + 0.5 * pt.z @ pt.P_eps_eps
    c = -rhs / pt.coefficient
    w = h + c * pt.y
    d_obs = None
    if observable is not None:
        g = np.asarray(observable_gradient(observable, jnp.asarray(pt.xi), args))
        d_obs = float(g[:m] @ w + g[m])
    return w, d_obs
