"""Natural continuation in one parameter: a secant predictor and a corrector (a Newton solve).

Solutions u(s) of a family are followed in a scalar s from the last solved value
toward a target. From the history (s_i, u_i), the predictor at s is the secant through
the last two distinct values (``secant_predict``),

    u_pred(s) = u₂ + (u₂ − u₁)(s − s₂)/(s₂ − s₁),

or u₂ when only one is known. The corrector is the caller's ``solve(u_pred, s)``, a
Newton solve at fixed s (``cycles.solve.damped_newton`` for the gait finder and the
reduced VHC search). A step that fails is halved, one that succeeds doubled (at most
``max_step``); the march stops when the step falls below ``min_step`` (``march``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["March", "march", "secant_predict"]


def secant_predict(history, s):
    """The secant predictor at ``s`` from ``history``, a sequence of (value, u): through the
    last two entries when their values differ, else the last u."""
    if len(history) >= 2 and history[-1][0] != history[-2][0]:
        (s1, u1), (s2, u2) = history[-2], history[-1]
        return u2 + (u2 - u1) * (s - s2) / (s2 - s1)
    return history[-1][1]


@dataclass(frozen=True)
class March:
    """The end of a ``march``: ``result`` of the last successful solve (None if none),
    ``reached`` whether it is at the target; on failure ``last`` is the last solved value,
    ``failed_at`` the value whose solve failed with the smallest step, ``why`` its reason."""

    result: Any
    reached: bool
    last: float
    failed_at: float = math.nan
    why: str = ""


def march(solve: Callable, history: list, target: float, *, step: float, min_step: float,
          max_step: float = math.inf) -> March:
    """Natural continuation from ``history[-1]`` to ``target``.

    ``solve(u_pred, s) -> (result, u, why)``: ``result`` is None when the corrector fails
    (``why`` says why), else ``u`` is the solution's vector, appended to ``history`` with
    its value s (``history`` is extended in place, so a later march continues the secant).
    The first step is ``step`` (its magnitude, toward the target); a failed step is halved
    and the march gives up once the step is below ``min_step``; a successful one doubles
    (capped at ``max_step``). The target itself is always solved last.
    """
    cur = history[-1][0]
    h = math.copysign(abs(step), target - cur)
    result = None
    while True:
        nxt = target if abs(target - cur) <= abs(h) else cur + h
        res, u, why = solve(secant_predict(history, nxt), nxt)
        if res is None:
            h *= 0.5
            if abs(h) < min_step or h == 0.0:
                return March(result, False, cur, nxt, why)
            continue
        result = res
        if nxt != history[-1][0]:
            history.append((nxt, u))
        cur = nxt
        if nxt == target:
            return March(result, True, cur)
        h = math.copysign(min(2.0 * abs(h), max_step), h)
