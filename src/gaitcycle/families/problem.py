"""Continuation problems, algorithms and options, kept apart as in BifurcationKit.

* ``GaitProblem``: what is continued: a model's period-k gait, the parameter leaf λ
  (any key of the parameter pytree, or a path of keys into nested dicts), the other
  parameters, and where to start.
* ``PseudoArclength`` / ``Natural``: how the next point is predicted and constrained.
* ``ContinuationOptions``: bounds on λ, step-size limits, the point budget, tolerances.

    >>> import gaitcycle as gc
    >>> from gaitcycle.families import GaitProblem, PseudoArclength, ContinuationOptions, continuation
    >>> prob = GaitProblem(gc.models.simplest, "slope", params={"slope": 0.009})
    >>> br = continuation(prob, PseudoArclength(), ContinuationOptions(p_max=0.016, ds=2e-3))
    >>> [(sp.kind, round(sp.param, 6)) for sp in br.special_points]
    [('period-doubling', 0.015104)]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..cycles.gait import Gait
from ..hybrid.integrate import AbstractIntegrator
from ..models import as_model
from ..models.base import Model
from .algorithms import Natural, PseudoArclength
from .kernel import Lens

__all__ = ["ContinuationOptions", "GaitProblem", "Natural", "PseudoArclength"]

KINDS = ("fold", "branch-point", "period-doubling", "neimark-sacker", "fall")


@dataclass(frozen=True)
class GaitProblem:
    """A period-k gait of ``model`` continued in the parameter ``param``.

    ``start``: a converged ``Gait`` (its parameters and period are used), a full-state
    guess, or None for the catalogued gait ``gait`` (found with ``find_gait``).
    ``params`` overrides the model's defaults; ``param`` is a key of the parameter
    dict, or a tuple of keys for a nested pytree. ``integrator``: any ``AbstractIntegrator``;
    None is ``Integrator()``, as for ``find_gait`` (built where a kernel is traced, so a
    process whose kernels are on disk does not import diffrax).
    """

    model: Model
    param: str | tuple
    params: Mapping[str, Any] | None = None
    start: Gait | Any | None = None
    gait: str | None = None
    k: int | None = None
    integrator: AbstractIntegrator | None = None

    def __post_init__(self):
        object.__setattr__(self, "model", as_model(self.model, what="GaitProblem: model"))  # a Model or its name
        path = (self.param,) if isinstance(self.param, str) else tuple(self.param)
        if not path:
            raise ValueError("GaitProblem: param must name a parameter, got an empty path")
        names = [p.name for p in self.model.params]
        if path[0] not in names:
            raise ValueError(
                f"GaitProblem: model {self.model.name!r} has no parameter {path[0]!r}; its parameters are: {', '.join(names)}"
            )
        if self.k is not None and not (isinstance(self.k, (int, np.integer)) and self.k >= 1):
            raise ValueError(f"GaitProblem: k must be an integer >= 1, got {self.k!r}")
        if isinstance(self.start, Gait) and self.params is not None:
            raise ValueError("GaitProblem: pass params= or a Gait as start=, not both (the gait carries its parameters)")

    @property
    def lens(self) -> Lens:
        return Lens((self.param,) if isinstance(self.param, str) else tuple(self.param))


def _positive(name, value, cls):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{cls}: {name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class ContinuationOptions:
    """Bounds, step control and budget of a continuation run.

    ``ds``: first step, signed (its sign sets the direction of λ); in the θ-norm for
    pseudo-arclength, in units of λ for natural continuation. The step grows by
    ``grow`` after a corrector that took at most ``fast_iter`` iterations and shrinks
    by ``shrink`` after a failure, or when the tangent turns by more than
    ``max_angle`` radians. ``stop_at`` lists special-point kinds that end the run.
    ``max_step_time``: a step longer than this is a loss of the gait (None: the
    integrator's ``t_max``). ``kmax``: the longest period the compiled kernel holds.
    """

    p_min: float = -math.inf
    p_max: float = math.inf
    ds: float = 1e-3
    ds_min: float = 1e-8
    ds_max: float = 5e-3
    max_points: int = 300
    tol: float = 1e-10
    max_iter: int = 10
    fast_iter: int = 3
    grow: float = 1.5
    shrink: float = 0.5
    max_angle: float = 0.3
    detect: bool = True
    locate_tol: float = 1e-11
    locate_max_iter: int = 60
    stop_at: tuple[str, ...] = ()
    max_step_time: float | None = None
    kmax: int = 64

    def __post_init__(self):
        cls = "ContinuationOptions"
        if not (self.p_min < self.p_max):
            raise ValueError(f"{cls}: p_min must be below p_max, got p_min={self.p_min!r}, p_max={self.p_max!r}")
        if not (isinstance(self.ds, (int, float)) and math.isfinite(self.ds) and self.ds != 0):
            raise ValueError(f"{cls}: ds must be a nonzero number (its sign sets the direction), got {self.ds!r}")
        for name in ("ds_min", "ds_max", "tol", "locate_tol", "max_angle"):
            _positive(name, getattr(self, name), cls)
        if not (self.ds_min <= abs(self.ds) <= self.ds_max):
            raise ValueError(f"{cls}: need ds_min <= |ds| <= ds_max, got {self.ds_min!r}, {self.ds!r}, {self.ds_max!r}")
        for name in ("max_points", "max_iter", "fast_iter", "kmax", "locate_max_iter"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ValueError(f"{cls}: {name} must be an integer >= 1, got {v!r}")
        if not (self.grow >= 1.0):
            raise ValueError(f"{cls}: grow must be >= 1, got {self.grow!r}")
        if not (0.0 < self.shrink < 1.0):
            raise ValueError(f"{cls}: shrink must be in (0, 1), got {self.shrink!r}")
        bad = [k for k in self.stop_at if k not in KINDS]
        if bad:
            raise ValueError(f"{cls}: stop_at has unknown kinds {bad}; known: {', '.join(KINDS)}")
        if self.max_step_time is not None:
            _positive("max_step_time", self.max_step_time, cls)
