"""Client code for the type check (tests/test_typing.py): the public API as a user calls it.

Never run, never collected by pytest (no ``test_`` prefix): ``mypy --strict`` checks that each
call below matches the annotated signatures shipped with ``py.typed`` and that the results have
the documented types. A public function without annotations, a renamed keyword or a changed
result type fails the check.
"""

from __future__ import annotations

import math

import numpy as np

import gaitcycle as gc
from gaitcycle.families import (Branch, ContinuationOptions, GaitProblem, Natural, OrbitDiagram, PseudoArclength,
                                SpecialPoint, cascade, continuation, orbit_diagram, switch_branch)
from gaitcycle.mechanics import Walker, planar_walker, point_masses


def first_gait() -> gc.Gait:
    model: gc.Model = gc.get_model("simplest")
    gait: gc.Gait = gc.find_gait(model, params={"slope": 0.009}, gait="long", k=1,
                                 integrator=gc.Integrator(), newton=gc.Newton(), throw=True)
    period: float = gait.period
    stable: bool = gait.stable
    print(period, stable, gait.multipliers, gait.state)
    return gait


def walk(gait: gc.Gait) -> gc.Walk:
    model = gc.get_model("simplest")
    w: gc.Walk = gc.simulate(model.system, gait.state, gait.params, 10, integrator=gc.LeanDOP853())
    print(w.strike_times, w.fell_at)
    return w


def branches(gait: gc.Gait) -> list[Branch]:
    model = gc.get_model("simplest")
    problem = GaitProblem(model, "slope", params={"slope": 0.009}, gait="long")
    options = ContinuationOptions(p_max=0.0196, ds=2e-3, ds_max=2e-3)
    branch: Branch = continuation(problem, PseudoArclength(), options)
    natural: Branch = continuation(problem, Natural(), options)
    points: list[SpecialPoint] = branch.special("period-doubling")
    doubled: Branch = switch_branch(problem, branch, points[0], PseudoArclength(), options)
    levels: list[Branch] = cascade(problem, PseudoArclength(), options, depth=2)
    diagram: OrbitDiagram = orbit_diagram(model, "slope", np.linspace(0.009, 0.019, 5))
    print(diagram, natural)
    return [branch, doubled, *levels]


def design(gait: gc.Gait) -> None:
    s: gc.Sensitivity = gc.sensitivity(gait, ["slope"])
    model = gc.get_model("powered")
    ident: gc.Identification = gc.identify(model, {"period": 3.9}, ["slope"])
    opt: gc.Optimization = gc.optimize(model, "spectral-radius", {"slope": (0.005, 0.015)})
    print(s, ident, opt)


def registry() -> list[gc.Model]:
    models: list[gc.Model] = gc.list_models()
    gc.register(models[0])
    return models


def errors() -> None:
    try:
        gc.find_gait(gc.get_model("compass"), params={"slope": math.radians(2.87)})
    except gc.UsageError as e:
        print(e.reason, e.hint)
    except gc.GaitNotFound as e:
        print(e.reason)
    except gc.ComputationError as e:
        print(e.hint)


def mechanics() -> type[Walker]:
    print(planar_walker, point_masses)
    return Walker
