"""Continuation algorithms: each owns its predictor and its corrector's constraint, as in BifurcationKit.

A branch point is u = (z, λ) ∈ Rᵐ⁺¹. From the accepted points (each with ``u``, its
unit tangent ``t`` and ``lam`` = λ) an algorithm predicts the next point û and gives
the row c of the bordered corrector's extra equation ⟨c, u − û⟩ = 0
(``families.kernel.correct``); after the correction it may reject the point (``check``).

* ``PseudoArclength``: û = u + ds t, c = W t (the arclength constraint ⟨t, u − û⟩_θ = 0);
  a point whose tangent turned by more than ``max_angle`` is rejected.
* ``Natural``: λ̂ = λ ± ds, ẑ by the secant through the last two points
  (``cycles.natural.secant_predict``), c = e_λ (λ fixed).

Both weigh the inner product by W = diag(θ/m, …, θ/m, 1 − θ) (BifurcationKit's ``dottheta``).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

from ..cycles.natural import secant_predict

__all__ = ["ContinuationAlgorithm", "Natural", "PseudoArclength"]


class ContinuationAlgorithm(abc.ABC):
    """A continuation strategy: ``predict`` the next point and the corrector's constraint row,
    ``correct`` it, ``check`` the corrected point. ``theta`` weighs the section state against λ."""

    theta: float = 0.5
    #: whether a branch can leave a point along an eigenvector with λ held (branch switching)
    leaves_along_eigenvectors: bool = True

    def weights(self, m: int) -> np.ndarray:
        """W = (θ/m, …, θ/m, 1 − θ): the weights of ⟨a, b⟩_θ = Σ Wᵢ aᵢ bᵢ."""
        return np.concatenate([np.full(m, self.theta / m), [1.0 - self.theta]])

    @abc.abstractmethod
    def predict(self, points, direction: float, ds: float, w: np.ndarray):
        """(û, c) from the accepted ``points`` (the last is the current one), the direction
        of travel in λ (±1, from the sign of ``ContinuationOptions.ds``) and the step ``ds`` > 0."""

    def correct(self, corrector, u_pred, c, prev):
        """The corrected point: ``corrector(û, c, t_ref)`` solves G(u) = 0 with ⟨c, u − û⟩ = 0
        (the bordered Newton of ``families.kernel``), the tangent oriented along ``prev``'s."""
        return corrector(u_pred, c, prev.t)

    def check(self, prev, new, w: np.ndarray, options) -> str:
        """Why the corrected point ``new`` (after ``prev``) is rejected, or ``""``."""
        return ""


@dataclass(frozen=True)
class PseudoArclength(ContinuationAlgorithm):
    """Tangent predictor and the arclength constraint ⟨t, u − û⟩_θ = 0 (Keller 1977).

    The inner product weighs the m section coordinates by θ/m and the parameter by
    1 − θ (BifurcationKit's ``dottheta``): ⟨a, b⟩_θ = θ/m Σ aᵢbᵢ + (1 − θ) a_λ b_λ.
    The tangent is exact: the null vector of G_u = [G_z, G_λ], both from autodiff.
    """

    theta: float = 0.5

    def __post_init__(self):
        if not (0.0 < self.theta < 1.0):
            raise ValueError(f"PseudoArclength: theta must be in (0, 1), got {self.theta!r}")

    def predict(self, points, direction, ds, w):
        a = points[-1]
        return a.u + ds * a.t, w * a.t

    def check(self, prev, new, w, options) -> str:
        cos = float(np.sum(w * new.t * prev.t))
        if cos < math.cos(options.max_angle):
            return f"the tangent turned by more than max_angle = {options.max_angle:g} rad"
        return ""


@dataclass(frozen=True)
class Natural(ContinuationAlgorithm):
    """Natural-parameter continuation: λ stepped by ds, z predicted by the secant.

    The baseline: it stops at a fold, where G_z is singular.
    """

    leaves_along_eigenvectors = False  # λ is its predictor's only step: it cannot leave at λ = λ*

    def predict(self, points, direction, ds, w):
        a = points[-1]
        lam_next = a.lam + direction * ds
        z_pred = secant_predict([(r.lam, r.u[:-1]) for r in points[-2:]], lam_next)
        e = np.zeros(a.u.shape[0])
        e[-1] = 1.0
        return np.concatenate([z_pred, [lam_next]]), e
