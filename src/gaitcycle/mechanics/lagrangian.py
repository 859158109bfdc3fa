"""Euler–Lagrange equations of a walker from its energies, by automatic differentiation.

For generalized coordinates q (n of them), a kinetic energy T(q, q̇, p) quadratic in q̇
and a potential V(q, p), the equations of motion are

    M(q) q̈ + c(q, q̇) + G(q) = B(q) u,

    M(q)    = ∂²T/∂q̇²                       mass matrix,
    c(q, q̇) = (∂²T/∂q̇ ∂q) q̇ − ∂T/∂q         Coriolis and centrifugal terms, c = C(q, q̇) q̇,
    G(q)    = ∂V/∂q                          gravity vector,

the first two from d/dt ∂T/∂q̇ = (∂²T/∂q̇ ∂q) q̇ + M q̈. Nothing here is specific to a
walker; ``point_masses`` writes T and V for a chain of point masses and rigid bodies.

Two derivations of the same M, c, G, chosen by ``derivation``:

- ``"autodiff"`` (the default): the methods ``mass_matrix``, ``coriolis``, ``gravity``
  below, with M and c of a ``point_masses`` T from the positions' Jacobians by forward mode
  only (``PointKinetic.inertia_terms``). These are the reference the symbolic one is tested
  against (tests/test_symbolic.py).
- ``"symbolic"`` (opt in): T and V are traced once and derived with SymPy into generated
  JAX code, common subexpressions eliminated (``mechanics.symbolic``): for the compass gait
  about the size of its closed form, and its field about 6x faster to evaluate. Where that
  declines (an operation it cannot read), it warns (``SymbolicFallbackWarning``) and the
  autodiff derivation is used. The compass model opts in. It is not the library's default
  because what it gains depends on the walker, against the SymPy time it costs at the first
  build (then cached on disk): measured on one 2-core machine, a cold ``find_gait`` took
  22.9 s by autodiff and 14.8 s symbolic for the compass, 32.2 s and 28.5 s for the torso
  biped, and 44 s and 57 s for the kneed walker (benchmarks/RESULTS.md, session 5). Its
  different last bits in batches of different sizes (once the reason it was off) came from
  FMA contraction, which ``gaitcycle._config`` now turns off for every derivation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

__all__ = ["DERIVATIONS", "Flow", "Lagrangian", "ParamValue", "PointKinetic", "PointPotential", "point_masses",
           "spd_solve"]

DERIVATIONS = ("symbolic", "autodiff")

_UNROLL = 6  # up to this size the Cholesky solve is unrolled into scalar operations


def spd_solve(A, b):
    """x = A⁻¹ b for a symmetric positive definite A (a mass matrix), by Cholesky.

    For n ≤ 6 the factorisation is unrolled into scalar operations that XLA fuses:
    a LAPACK call per right-hand side evaluation costs more than the whole flow of a
    small walker (about 30 % of a compass-gait stride).
    """
    n = A.shape[0]
    if n > _UNROLL:
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(A, lower=True), b)
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        L[j][j] = jnp.sqrt(A[j, j] - sum(L[j][k] ** 2 for k in range(j)))
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)


@dataclass(frozen=True)
class Lagrangian:
    """The mechanics of ``kinetic(q, qdot, p)`` and ``potential(q, p)`` with n coordinates.

    ``input_matrix(q, p) -> (n, k)`` is B, the map from inputs u to generalized forces
    (None for a passive system). ``derivation`` ("symbolic" or "autodiff", see the module
    docstring) is how the flow gets M, c and G; ``mass_matrix``, ``coriolis`` and ``gravity``
    are always the autodiff ones. Frozen and made of functions only, so that compiled
    kernels can be keyed on it (``gaitcycle._kernels``).
    """

    kinetic: Callable
    potential: Callable
    n: int
    input_matrix: Callable | None = None
    derivation: str = "autodiff"

    def __post_init__(self):
        if not callable(self.kinetic):
            raise ValueError(f"kinetic must be a function T(q, qdot, p), got {self.kinetic!r}")
        if not callable(self.potential):
            raise ValueError(f"potential must be a function V(q, p), got {self.potential!r}")
        if not (isinstance(self.n, int) and self.n >= 1):
            raise ValueError(f"n (number of coordinates) must be an int >= 1, got {self.n!r}")
        if self.input_matrix is not None and not callable(self.input_matrix):
            raise ValueError(f"input_matrix must be a function B(q, p) or None, got {self.input_matrix!r}")
        if self.derivation not in DERIVATIONS:
            raise ValueError(f"derivation must be one of {DERIVATIONS}, got {self.derivation!r}")

    def mass_matrix(self, q, p):
        """M(q) = ∂²T/∂q̇² (exact for T quadratic in q̇, so evaluated at q̇ = 0)."""
        dT = jax.grad(self.kinetic, argnums=1)
        return jax.jacfwd(dT, argnums=1)(q, jnp.zeros_like(q), p)

    def coriolis(self, q, qdot, p):
        """c(q, q̇) = (∂²T/∂q̇∂q) q̇ − ∂T/∂q, the velocity-product terms C(q, q̇) q̇."""
        momentum = lambda q_: jax.grad(self.kinetic, argnums=1)(q_, qdot, p)  # noqa: E731
        _, dmom = jax.jvp(momentum, (q,), (qdot,))
        return dmom - jax.grad(self.kinetic, argnums=0)(q, qdot, p)

    def gravity(self, q, p):
        """G(q) = ∂V/∂q."""
        return jax.grad(self.potential, argnums=0)(q, p)

    def equations(self, q, p):
        """The symbolic derivation (``mechanics.symbolic.Equations``) for arguments shaped as
        ``q`` and ``p``, or None (autodiff) when ``derivation="autodiff"`` or it declined."""
        if self.derivation != "symbolic":
            return None
        from . import symbolic

        return symbolic.derive(self.kinetic, self.potential, self.n, q, p)

    def mass_and_forces(self, q, qdot, p):
        """(M, c + G) by this Lagrangian's ``derivation`` (autodiff: M and c from
        ``PointKinetic.inertia_terms`` when T is a sum over points and bodies, the same
        matrices by forward mode only, ~10x cheaper than differentiating T)."""
        eqs = self.equations(q, p)
        if eqs is not None:
            return eqs.mass_and_forces(q, qdot, p)
        if callable(getattr(self.kinetic, "inertia_terms", None)):
            M, c = self.kinetic.inertia_terms(q, qdot, p)
        else:
            M, c = self.mass_matrix(q, p), self.coriolis(q, qdot, p)
        return M, c + self.gravity(q, p)

    def accelerations(self, q, qdot, p, u=None):
        """q̈ solving M q̈ = B u − c − G: without input, by the symbolic solve where there is one
        (``symbolic.Equations.accelerations``, smaller than a numeric one); otherwise
        ``mass_and_forces`` and the unrolled Cholesky ``spd_solve``."""
        if u is None:
            eqs = self.equations(q, p)
            if eqs is not None and eqs.solved is not None:
                return eqs.accelerations(q, qdot, p)
        M, f = self.mass_and_forces(q, qdot, p)
        rhs = -f
        if u is not None:
            if self.input_matrix is None:
                raise ValueError("an input u was given but the Lagrangian has no input_matrix B(q, p)")
            rhs = rhs + self.input_matrix(q, p) @ u
        return spd_solve(M, rhs)

    def energy(self, q, qdot, p):
        """Total energy T + V."""
        return self.kinetic(q, qdot, p) + self.potential(q, p)

    def flow(self, control: Callable | None = None) -> Callable:
        """The first-order flow ẋ = f(x, p) for x = (q, q̇), with optional feedback u = control(x, p)."""
        if control is not None and self.input_matrix is None:
            raise ValueError("control was given but the Lagrangian has no input_matrix B(q, p)")
        if control is not None and not callable(control):
            raise ValueError(f"control must be a function u(x, p), got {control!r}")
        return Flow(self, control)


@dataclass(frozen=True)
class Flow:
    """ẋ = (q̇, q̈(q, q̇, u)) for x = (q, q̇); a callable ``flow(x, p)``."""

    lagrangian: Lagrangian
    control: Callable | None = None

    def __call__(self, x, p):
        n = self.lagrangian.n
        q, qdot = x[:n], x[n:]
        u = None if self.control is None else self.control(x, p)
        return jnp.concatenate([qdot, self.lagrangian.accelerations(q, qdot, p, u)])


def point_masses(positions: Callable, masses: Callable, gravity: str | Callable, *, angles=None, inertias=None):
    """Kinetic and potential energy of planar point masses (and optional rigid-body inertias).

    ``positions(q, p) -> (k, 2)`` gives the (horizontal, vertical) position of each mass,
    ``masses(p) -> (k,)`` their masses and ``gravity`` names the parameter that holds the
    acceleration g (vertical axis up), e.g. ``gravity="gravity"`` reads ``p["gravity"]``.
    A function ``gravity(p)`` is still accepted; a lambda there is deprecated (give the
    parameter's name: a name is a stable identity, so the compiled kernels are cached on disk). Optional ``angles(q, p) -> (j,)`` and ``inertias(p) -> (j,)`` add the
    rotational energy ½ I ω² of rigid bodies about their centres of mass (at ``positions``).

        T = Σ ½ mᵢ |ṙᵢ|² + Σ ½ Iⱼ ωⱼ²,     V = g Σ mᵢ yᵢ,

    with the velocities ṙᵢ = (∂rᵢ/∂q) q̇ by forward-mode autodiff.
    Returns ``(kinetic, potential)``.
    """
    if (angles is None) != (inertias is None):
        raise ValueError("point_masses: give both angles and inertias, or neither")
    if isinstance(gravity, str):
        if not gravity:
            raise ValueError("point_masses: gravity must name a parameter, e.g. gravity=\"gravity\", got ''")
        gravity = ParamValue(gravity)
    elif callable(gravity) and getattr(gravity, "__name__", "") == "<lambda>":
        import warnings

        warnings.warn('point_masses(..., gravity=lambda p: p[NAME]) is deprecated: name the parameter, '
                      'point_masses(..., gravity="NAME")', DeprecationWarning, stacklevel=2)
    for name, fn in (("positions", positions), ("masses", masses), ("gravity", gravity)):
        if not callable(fn):
            raise ValueError(f"point_masses: {name} must be a function, got {fn!r}"
                             + ("; gravity may also name a parameter, e.g. gravity=\"gravity\"" if name == "gravity" else ""))
    return PointKinetic(positions, masses, angles, inertias), PointPotential(positions, masses, gravity)


@dataclass(frozen=True)
class ParamValue:
    """``ParamValue(name)(p) = p[name]``: a parameter read by name (a stable, hashable function)."""

    name: str

    def __call__(self, p):
        return p[self.name]


@dataclass(frozen=True)
class PointKinetic:
    """T = Σ ½ mᵢ |ṙᵢ|² + Σ ½ Iⱼ ωⱼ², velocities by forward-mode autodiff of the positions."""

    positions: Callable
    masses: Callable
    angles: Callable | None = None
    inertias: Callable | None = None

    def inertia_terms(self, q, qdot, p):
        """(M, c) without differentiating T: with rᵢ(q) and its Jacobian Jᵢ, Lagrange's identity
        d/dt ∂T/∂q̇ − ∂T/∂q = Σ mᵢ Jᵢᵀ r̈ᵢ and r̈ᵢ = Jᵢ q̈ + (∂²rᵢ/∂q²)[q̇, q̇] give

            M = Σ mᵢ JᵢᵀJᵢ + Σ Iⱼ aⱼaⱼᵀ,   c = Σ mᵢ Jᵢᵀ (∂²rᵢ/∂q²)[q̇, q̇] + Σ Iⱼ aⱼ (∂²θⱼ/∂q²)[q̇, q̇],

        aⱼ = ∂θⱼ/∂q, all by forward mode (jacfwd and a jvp of a jvp)."""

        def terms(fn, weights):
            J = jax.jacfwd(fn)(q)
            acc = jax.jvp(lambda q_: jax.jvp(fn, (q_,), (qdot,))[1], (q,), (qdot,))[1]
            J2, a2 = J.reshape(-1, q.shape[0]), acc.reshape(-1)
            w = jnp.broadcast_to(weights[:, None], J.shape[:-1]).reshape(-1) if J.ndim == 3 else weights
            # written-out sums over the few rows: XLA on CPU sends even a tiny matmul to a library call
            M = c = 0.0
            for r in range(J2.shape[0]):
                wJ = w[r] * J2[r]
                M = M + wJ[:, None] * J2[r][None, :]
                c = c + wJ * a2[r]
            return M, c

        M, c = terms(lambda q_: self.positions(q_, p), self.masses(p))
        if self.angles is not None:
            Ma, ca = terms(lambda q_: self.angles(q_, p), self.inertias(p))
            M, c = M + Ma, c + ca
        return M, c

    def __call__(self, q, qdot, p):
        _, v = jax.jvp(lambda q_: self.positions(q_, p), (q,), (qdot,))
        T = 0.5 * jnp.sum(self.masses(p) * jnp.sum(v**2, axis=-1))
        if self.angles is not None:
            _, w = jax.jvp(lambda q_: self.angles(q_, p), (q,), (qdot,))
            T = T + 0.5 * jnp.sum(self.inertias(p) * w**2)
        return T


@dataclass(frozen=True)
class PointPotential:
    """V = g Σ mᵢ yᵢ (vertical axis up)."""

    positions: Callable
    masses: Callable
    gravity: Callable

    def __call__(self, q, p):
        return self.gravity(p) * jnp.sum(self.masses(p) * self.positions(q, p)[:, 1])
