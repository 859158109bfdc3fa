"""Freidovich, Mettin, Shiriaev & Spong: the printed numbers that the reduced search reproduces."""

from __future__ import annotations

import math

from ..errors import ComputationError
from ..theory.vhc.search import Cycle, search, stability_boundary

__all__ = ["reproduction_rows"]


def reproduction_rows(cycles: list[Cycle] | None = None) -> list[dict]:
    """The Freidovich et al. numbers this module reproduces: printed against ours (see docs/vhc.md).

    ``cycles``: the reduced search at 2.87 deg, if already computed.
    """
    import gaitcycle as gc

    model = gc.get_model("compass")
    if cycles is None:
        cycles = search(model, model.make_params({"slope": math.radians(2.87)}))
    stable = next((c for c in cycles if c.d_root == 0 and c.stable), None)
    if stable is None:
        raise ComputationError("the reduced search found no stable cycle on root 0 of (22) at 2.87 deg",
                               "run `gaitcycle vhc compass --set slope=2.87deg` to see what it finds")
    rows = [
        {"quantity": "stable cycle q(0+), qdot(0+) by the reduced search (Prop. 1)", "location": "(29)",
         "printed": ["0.21689", "-0.31708", "-1.08428", "-0.39728"], "ours": [float(v) for v in stable.state],
         "explanation": ""},
        {"quantity": "a = theta(0) of the constraint", "location": "Sec. V, after (30)", "printed": "0.21689",
         "ours": float(stable.state[0]), "explanation": ""},
        {"quantity": "b = theta_dot(0)", "location": "Sec. V, after (30)", "printed": "-1.08428",
         "ours": float(stable.state[2]), "explanation": ""},
        {"quantity": "phi(theta(0))", "location": "Sec. V, after (30)", "printed": "-0.31708",
         "ours": float(stable.state[1]), "explanation": ""},
        {"quantity": "phi'(theta(0)) = f/b", "location": "Sec. V, after (30)", "printed": "0.36640",
         "ours": float(stable.state[3] / stable.state[2]), "explanation": ""},
        {"quantity": "stable cycle loses stability at slope (deg; printed '~4.4')", "location": "Sec. IV, Fig. 2",
         "printed": "4.4",
         "ours": math.degrees(stability_boundary(model, stable, math.radians(4.0), math.radians(4.8), tol=1e-7)),
         "explanation": ""},
    ]
    return rows

