"""Section coordinates: charts z = c(x, p) and lifts x = ℓ(z, p) of the post-impact set.

The stride map P lands on the image of the guard under the reset, a set of dimension
m ≤ n − 1. Newton's method and the multipliers work in m coordinates z on that set;
the full-state Jacobian has n − m further eigenvalues that are zero by construction
(the *trivial* multipliers), which are reported but not used for stability.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx

__all__ = ["Section", "FullState", "PostImpactSection"]


class Section(eqx.Module):
    """Abstract section: ``chart(x, p) -> z``, ``lift(z, p) -> x``, ``names``."""

    def chart(self, x, p):
        raise NotImplementedError

    def lift(self, z, p):
        raise NotImplementedError

    @property
    def names(self) -> tuple[str, ...]:
        raise NotImplementedError

    @property
    def dim(self) -> int:
        return len(self.names)


class FullState(Section):
    """All n state coordinates; the trivial multipliers then appear among the eigenvalues."""

    state_names: tuple[str, ...] = eqx.field(static=True)

    def chart(self, x, p):
        return x

    def lift(self, z, p):
        return z

    @property
    def names(self):
        return self.state_names


class PostImpactSection(Section):
    """The post-impact set parametrised by m of the state's coordinates.

    ``lift(z, p)`` must return a state on the reset's image, and ``chart(lift(z)) = z``.
    ``constraint(x, p) -> (r,)``: further equations that hold on the lifted set beyond the
    guard's, such as a conserved energy that the section fixes (a runner's apex map at fixed
    energy); ``Model.check_section`` projects its samples onto them too. None: none.
    """

    chart_fn: Callable = eqx.field(static=True)
    lift_fn: Callable = eqx.field(static=True)
    coord_names: tuple[str, ...] = eqx.field(static=True)
    constraint: Callable | None = eqx.field(static=True, default=None)

    def chart(self, x, p):
        return self.chart_fn(x, p)

    def lift(self, z, p):
        return self.lift_fn(z, p)

    @property
    def names(self):
        return self.coord_names
