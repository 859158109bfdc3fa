"""A planar walker from its energies: flow, impact map and relabelling, as a gaitcycle Model.

    >>> import jax.numpy as jnp
    >>> import gaitcycle as gc
    >>> walker = gc.models.compass.walker      # built from point positions only
    >>> p = gc.get_model("compass").make_params()
    >>> walker.mass_matrix(jnp.array([0.2, -0.3]), p)  # the paper's [[p1, -p2 cos(q1 - q2)], [., p3]]
    Array([[16.25     , -2.1939564],
           [-2.1939564,  1.25     ]], dtype=float64)
    >>> walker.reset()(jnp.array([-0.3, 0.2, -1.4, -1.7]), p)  # impact (4), then relabelling (3)
    Array([ 0.2       , -0.3       , -1.06721785, -0.47314356], dtype=float64)

The user writes the kinetic energy T(q_e, q̇_e, p) and potential V(q_e, p) of the
chain *free in the plane*: q_e = (q, x₀, y₀) holds the n angles q and the position
(x₀, y₀) of the stance foot. Then

- the swing phase (stance foot pinned at the origin) has the Lagrangian with
  x₀ = y₀ = ẋ₀ = ẏ₀ = 0, whose M, c, G come from ``Lagrangian`` by autodiff;
- the strike is the plastic impact of ``mechanics.impact`` with the swing-foot point
  ``swing_foot(q_e, p)``, followed by the relabelling ``relabel(q, p)`` that renames
  the legs. The angles q must not depend on the foot position (absolute or relative
  link angles do not), so that the relabelled velocities are ∂relabel/∂q · q̇⁺.

State x = (q, q̇). Parameters are the pytree ``p`` throughout, never captured.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from ..hybrid.section import FullState, Section
from ..hybrid.system import Guard, HybridSystem
from .impact import contact_jacobian, plastic_impact
from .lagrangian import Lagrangian

__all__ = ["Reset", "StickFigure", "Walker", "builds_models", "planar_walker"]

# The class ``Walker.model`` instantiates (``gaitcycle.models.Model``). Mechanics is an inner
# ring and never imports models at import time; the models ring hands its class in with
# ``builds_models`` when it is imported, which ``Walker.model`` makes sure of on first use.
_MODEL_CLASS: type | None = None


def builds_models(cls: type) -> type:
    """Class decorator: ``cls(**walker.model_fields(...))`` is what ``Walker.model`` returns."""
    global _MODEL_CLASS
    _MODEL_CLASS = cls
    return cls


@dataclass(frozen=True)
class Walker:
    """Mechanics of a planar walker: ``kinetic``, ``potential`` and ``swing_foot`` in
    extended coordinates q_e = (q, x₀, y₀); ``relabel(q, p) -> q`` after a strike.

    ``coordinates`` names the n angles. ``input_matrix(q, p) -> (n, k)`` maps inputs
    (joint torques) to generalized forces; internal torques do not act on (x₀, y₀).
    ``derivation`` ("autodiff", the default, or "symbolic") is how the flow and the impact
    get M, c, G, D_e and J_c (``Lagrangian``; ``mechanics.symbolic``). Frozen and made of
    functions, so compiled kernels can be keyed on it.
    """

    kinetic: Callable
    potential: Callable
    swing_foot: Callable
    relabel: Callable
    coordinates: tuple[str, ...]
    input_matrix: Callable | None = None
    derivation: str = "autodiff"

    def __post_init__(self):
        for name in ("kinetic", "potential", "swing_foot", "relabel"):
            fn = getattr(self, name)
            if not callable(fn):
                raise ValueError(f"Walker: {name} must be a function, got {fn!r}")
        coordinates = tuple(self.coordinates) if isinstance(self.coordinates, (tuple, list)) else self.coordinates
        if not (isinstance(coordinates, tuple) and coordinates
                and all(isinstance(c, str) and c.isidentifier() and c.isascii() for c in coordinates)):
            raise ValueError(f"Walker: coordinates must be a sequence of ASCII identifiers, got {self.coordinates!r}")
        object.__setattr__(self, "coordinates", coordinates)
        if self.input_matrix is not None and not callable(self.input_matrix):
            raise ValueError(f"Walker: input_matrix must be a function B(q, p), got {self.input_matrix!r}")
        n = len(coordinates)
        B_e = None if self.input_matrix is None else _ExtendedInput(self.input_matrix, n)
        # derived, not fields: they follow from the fields above
        object.__setattr__(self, "free", Lagrangian(self.kinetic, self.potential, n + 2, B_e, self.derivation))
        object.__setattr__(self, "stance", Lagrangian(_PinnedKinetic(self.kinetic), _PinnedPotential(self.potential),
                                                      n, self.input_matrix, self.derivation))

    @property
    def n(self) -> int:
        return len(self.coordinates)

    @property
    def state_names(self) -> tuple[str, ...]:
        return (*self.coordinates, *(f"{c}_dot" for c in self.coordinates))

    @staticmethod
    def extend(q):
        """q_e = (q, 0, 0): the stance foot at the origin, or at rest for velocities."""
        return _extend(q)

    # -- swing phase -------------------------------------------------------------
    def mass_matrix(self, q, p):
        return self.stance.mass_matrix(q, p)

    def coriolis(self, q, qdot, p):
        return self.stance.coriolis(q, qdot, p)

    def gravity(self, q, p):
        return self.stance.gravity(q, p)

    def energy(self, x, p):
        """Total energy T + V of the state x = (q, q̇), stance foot at the origin."""
        return self.stance.energy(x[: self.n], x[self.n :], p)

    def flow(self, control: Callable | None = None) -> Callable:
        """ẋ = f(x, p) of the swing phase, with optional feedback u = control(x, p)."""
        return self.stance.flow(control)

    # -- strike --------------------------------------------------------------------
    def impact(self, x_minus, p, w=None):
        """Extended velocities after the strike and the ground impulse: ``(qdot_e_plus, I)``.

        Fridman et al. (5)–(6); ``w`` is an optional torque impulse (entering as B_e w).
        D_e and J_c by ``derivation`` (the autodiff ones where the symbolic one declines).
        """
        q, qdot = x_minus[: self.n], x_minus[self.n :]
        qe = self.extend(q)
        D_e, J_c = self.impact_matrices(qe, p)
        gen = None
        if w is not None:
            if self.free.input_matrix is None:
                raise ValueError("a torque impulse w was given but the Walker has no input_matrix")
            gen = self.free.input_matrix(qe, p) @ w
        return plastic_impact(D_e, J_c, self.extend(qdot), gen)

    def impact_matrices(self, qe, p):
        """(D_e(q_e), J_c(q_e)): the extended inertia and the swing-foot Jacobian ∂r_swing/∂q_e."""
        if self.derivation == "symbolic":
            from . import symbolic

            eqs = symbolic.derive(self.free.kinetic, self.free.potential, self.n + 2, qe, p, forces=False)
            jac = symbolic.derive_jacobian(self.swing_foot, qe, p)
            if eqs is not None and jac is not None:
                return eqs.mass_matrix(qe, p), jac(qe, p)
        return self.free.mass_matrix(qe, p), contact_jacobian(self.swing_foot, qe, p)

    def reset(self, impulse: Callable | None = None) -> Callable:
        """Δ(x⁻, p): plastic impact, then relabelling; optional torque impulse w = impulse(x⁻, p)."""
        if impulse is not None and not callable(impulse):
            raise ValueError(f"impulse must be a function w(x, p), got {impulse!r}")
        return Reset(self, impulse)

    # -- as a hybrid system and a model ------------------------------------------------
    def system(self, guard: Guard, *, fall: Callable | None = None, control=None, impulse=None) -> HybridSystem:
        return HybridSystem(
            flow=self.flow(control),
            guard=guard,
            reset=self.reset(impulse),
            fall=fall,
            state_names=self.state_names,
        )

    def model_fields(
        self,
        name: str,
        *,
        guard: Guard,
        params: Sequence,
        section: Section | None = None,
        fall: Callable | None = None,
        gaits: Mapping | None = None,
        check: Callable | None = None,
        title: str = "",
        citation: str = "",
        fall_text: str = "",
        control: Callable | None = None,
        impulse: Callable | None = None,
        geometry: Callable | None = None,
        units: Mapping | None = None,
    ) -> dict:
        """The fields of this walker's ``Model``: its hybrid system (``system``), the section
        (default: the full state), the parameters, catalogued gaits and descriptions.

        ``geometry(x, p)`` gives the links' polylines for drawing (see ``Model.geometry``);
        without one, a walker whose kinetic energy comes from ``point_masses`` is drawn as
        the ``StickFigure`` through its point positions.
        """
        if geometry is None and callable(getattr(self.kinetic, "positions", None)):
            geometry = StickFigure(self)
        system = self.system(guard, fall=fall, control=control, impulse=impulse)
        return dict(
            name=name,
            title=title or name,
            citation=citation,
            system=system,
            section=section if section is not None else FullState(system.state_names),
            params=tuple(params),
            gaits=dict(gaits or {}),
            check=check,
            fall_text=fall_text,
            geometry=geometry,
            units=dict(units or {}),
        )

    def model(self, name: str, **options):
        """A ``Model`` (registrable, usable by ``find_gait`` and the CLI) of this walker.

        ``options`` are those of ``model_fields``; ``geometry(x, p)`` gives the links'
        polylines for drawing (see ``Model.geometry``).
        """
        if _MODEL_CLASS is None:  # the models ring registers its class when imported: on first need
            import importlib

            importlib.import_module("gaitcycle.models.base")
        if _MODEL_CLASS is None:
            raise RuntimeError("Walker.model: gaitcycle.models is not imported; `import gaitcycle` first")
        return _MODEL_CLASS(**self.model_fields(name, **options))


def planar_walker(
    name: str,
    *,
    kinetic: Callable,
    potential: Callable,
    swing_foot: Callable,
    relabel: Callable,
    coordinates: Sequence[str],
    guard: Guard,
    params: Sequence,
    input_matrix: Callable | None = None,
    derivation: str = "autodiff",
    **model_options,
):
    """Build the ``Walker`` and its ``Model`` in one call; returns ``(walker, model)``.

    ``model_options`` are those of ``Walker.model`` (section, fall, gaits, check, title,
    citation, fall_text, control, impulse, geometry).
    """
    walker = Walker(kinetic, potential, swing_foot, relabel, tuple(coordinates), input_matrix=input_matrix,
                    derivation=derivation)
    return walker, walker.model(name, guard=guard, params=params, **model_options)


@dataclass(frozen=True)
class StickFigure:
    """The default drawing of a walker built by ``point_masses``: a ``geometry(x, p)``.

    With the stance foot at the origin (q_e = (q, 0, 0)), the polyline ``links`` runs
    from the stance foot through the point positions rᵢ(q_e, p) in the order
    ``positions`` lists them, to the swing foot; each point is also drawn as a dot
    ``point_i``; ``swing_foot`` (1, 2) is where the next stance foot lands. It shows the
    motion of the masses, not the true shape of the links, which the energies do not know.
    """

    walker: Walker

    def __call__(self, x, p):
        w = self.walker
        qe = w.extend(jnp.asarray(x)[: w.n])
        pts = jnp.reshape(w.kinetic.positions(qe, p), (-1, 2))
        foot = jnp.reshape(w.swing_foot(qe, p), (1, 2)).astype(pts.dtype)
        lines = {"links": jnp.concatenate([jnp.zeros((1, 2), pts.dtype), pts, foot])}
        lines.update({f"point_{i + 1}": pts[i : i + 1] for i in range(pts.shape[0])})
        lines["swing_foot"] = foot
        return lines


@dataclass(frozen=True)
class Reset:
    """Δ(x⁻, p) of a ``Walker``: impact (Fridman (5)–(6)) and relabelling; a callable ``reset(x, p)``."""

    walker: Walker
    impulse: Callable | None = None

    def __call__(self, x, p):
        w, n = self.walker, self.walker.n
        qdot_e, _ = w.impact(x, p, None if self.impulse is None else self.impulse(x, p))
        q_new, qdot_new = jax.jvp(lambda q: w.relabel(q, p), (x[:n],), (qdot_e[:n],))
        return jnp.concatenate([q_new, qdot_new])


def _extend(q):
    return jnp.concatenate([q, jnp.zeros(2, dtype=jnp.result_type(q, float))])


@dataclass(frozen=True)
class _PinnedKinetic:
    kinetic: Callable

    def __call__(self, q, qdot, p):
        return self.kinetic(_extend(q), _extend(qdot), p)

    def __getattr__(self, name):
        # inertia_terms exactly when the wrapped kinetic energy has them (PointKinetic)
        if name == "inertia_terms" and callable(getattr(self.kinetic, "inertia_terms", None)):
            return self._pinned_inertia_terms
        raise AttributeError(name)

    def _pinned_inertia_terms(self, q, qdot, p):
        """The free walker's (M, c) with the stance foot's two coordinates held at zero."""
        n = q.shape[0]
        M, c = self.kinetic.inertia_terms(_extend(q), _extend(qdot), p)
        return M[:n, :n], c[:n]


@dataclass(frozen=True)
class _PinnedPotential:
    potential: Callable

    def __call__(self, q, p):
        return self.potential(_extend(q), p)


@dataclass(frozen=True)
class _ExtendedInput:
    input_matrix: Callable
    n: int

    def __call__(self, qe, p):
        B = self.input_matrix(qe[: self.n], p)
        return jnp.concatenate([B, jnp.zeros((2, B.shape[1]), B.dtype)])
