"""The strike time enclosed, with the arming rule proved, and the stride map enclosed.

A stride watches its crossings in order: the arming crossings (``Guard.armed_after``), then
the guard. On every validated step, with s the watched surface, d its direction (+1 UP,
−1 DOWN) and s, ṡ = ∇s·f enclosed over the whole step:

* **no crossing** where s ≠ 0 on the step, or d·ṡ < 0 (s can only cross against d, which is
  not this event), or d·ṡ > 0 and s has the sign of d at the step's start or the sign of −d
  at its end;
* **one crossing** where d·ṡ > 0 on the step, s has the sign of −d at its start and of d at
  its end (monotone, so exactly one zero, crossed in direction d);
* anything else is not decided, and the proof stops there (a refusal with the reason).

When an arming crossing happens in a step, the next watched surface must have no crossing
in that step. So the strike found is the first crossing of the guard in its direction after
the arming crossings, in order, each proved to have happened: the stride the engine takes.
A stride that starts on the guard (the simplest walker: h = 0 at t = 0) needs no special
case: its first piece has ṡ against the watched arming direction, so "no crossing" holds.

The strike time T is then enclosed by interval Newton on g(τ) = s(φ_τ(X)) in the strike step:
with τ̂ a float estimate, N = τ̂ − g(τ̂)/ġ([τ]) contains every zero (mean value theorem), and
T = N ∩ [τ] is narrowed twice. The pre-impact state is enclosed as φ_T(X), and
Φ(T) = V(T) Φ over the same T.

The fall surface (the hip on the ground) is proved negative on every piece, or, where it is
smooth, ≤ 0 at the piece's start and decreasing on it (the rimless wheel starts on its fall
surface).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .balls import BallModel
from .taylor import LohnerSet, advance, step, step_size, taylor_coefficients

__all__ = ["StrikeEnclosure", "NotProved", "flow_to_strike"]


class NotProved(Exception):
    """A step of the proof did not succeed; ``args[0]`` says which and why."""


def _fl():
    import flint

    return flint


@dataclass
class StrikeEnclosure:
    """``T`` (ball), ``x_minus`` (balls), ``Phi`` (arb_mat ∂φ_T/∂x₀ over the set), ``steps``."""

    T: object
    x_minus: list
    Phi: object
    steps: int


def _classify(s_hull, sdot, s_start, s_end, d):
    """'none', 'crossed' or None (undecided) for one surface on one step."""
    if s_hull > 0 or s_hull < 0:
        return "none"
    ds = sdot * d
    if ds < 0:
        return "none"
    if ds > 0:
        if s_start * d < 0 and s_end * d > 0:
            return "crossed"
        if s_start * d > 0 or s_end * d < 0:
            return "none"
    return None


def _predict(bm, st, surface, d, h):
    """A float estimate of the first zero in direction d of the surface along the point
    trajectory in (0, h], or None (it only places the step's end; the proof does not use it)."""
    fl = _fl()
    grid = np.linspace(0.0, h, 33)

    coeffs = np.array([[float(c.mid()) for c in ck] for ck in st])  # (p+1, n)

    def s_at(tau):
        x = sum(coeffs[k] * tau**k for k in range(len(coeffs)))
        return float(surface.run([fl.arb(float(v)) for v in x])[0].mid())

    vals = [s_at(t) for t in grid]
    for a, b, va, vb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if d * va <= 0 < d * vb:
            lo, hi = a, b
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if d * s_at(mid) <= 0:
                    lo = mid
                else:
                    hi = mid
            return 0.5 * (lo + hi)
    return None


def flow_to_strike(bm: BallModel, S0: LohnerSet, *, order: int = 20, max_steps: int = 400,
                   max_time: float = 50.0, margin: float = 1e-4, pieces: int = 8) -> StrikeEnclosure:
    """The validated stride from the set ``S0`` (a subset of the lifted section, ℓ(Z)) to the
    strike (raises ``NotProved``)."""
    fl = _fl()
    n = bm.n
    S = S0
    Phi = fl.arb_mat(np.eye(n).tolist())
    t = fl.arb(0)
    watch = 0
    last = len(bm.surfaces) - 1
    for k in range(max_steps):
        xc = taylor_coefficients(bm, [fl.arb(c) for c in S.center], order)
        h = step_size(bm, xc, order)
        tau_star = _predict(bm, xc, bm.surfaces[watch], bm.directions[watch], h)
        if tau_star is not None:
            h = min(h, tau_star + margin)
        st, h_or_reason = step(bm, S, h, order, x_coeffs=xc)
        if st is None:
            raise NotProved(f"step {k + 1}: {h_or_reason}")
        h = h_or_reason
        if tau_star is not None and tau_star >= h:
            tau_star = None
        S_end, V_end = advance(st)
        # the step in K pieces: each piece's enclosure is tighter than the whole step's
        cuts = [fl.arb(st.h * j / pieces) for j in range(pieces + 1)]
        at_cut = [S.hull()] + [st.at(c)[0] for c in cuts[1:-1]] + [S_end.hull()]
        for j in range(pieces):
            piece = cuts[j].union(cuts[j + 1])
            hull, _ = st.at(piece)
            if bm.fall is not None:
                fall = bm.fall.run(hull)
                # excluded where negative on the piece, or (with its rate) ≤ 0 at the piece's start and decreasing
                starts = (k == 0 and j == 0 and bm.start_not_fallen) or bm.fall.run(at_cut[j])[0] <= 0
                if not (fall[0] < 0 or (len(fall) > 1 and fall[1] < 0 and starts)):
                    raise NotProved(f"step {k + 1}: the fall surface is not excluded (its enclosure {fall[0]} is not < 0)")
            crossed_here = False
            for i in range(watch, last + 1):
                surf, d = bm.surfaces[i], bm.directions[i]
                s_hull, sdot = surf.run(hull)[:2]
                c = _classify(s_hull, sdot, surf.run(at_cut[j])[0], surf.run(at_cut[j + 1])[0], d)
                if i > watch:  # the next crossing, watched from inside this piece: it must not happen here
                    if c != "none":
                        raise NotProved(f"step {k + 1}: crossing {i} is not excluded in the piece where "
                                        f"crossing {watch} happens")
                    break
                if c is None:
                    raise NotProved(f"step {k + 1} (t = {float(t.mid()):.6f}): the crossing of surface {i} "
                                    f"(direction {'UP' if d > 0 else 'DOWN'}) is not decided: s = {s_hull}, "
                                    f"ṡ = {sdot}")
                crossed_here = c == "crossed"
                if not crossed_here or i == last:
                    break
            if crossed_here and watch == last:
                return _strike(bm, st, t, Phi, k + 1, tau_star, piece)
            if crossed_here:
                watch += 1
        Phi = V_end * Phi
        S = S_end
        t = t + st.h
        if float(t.mid()) > max_time:
            break
    raise NotProved(f"no strike proved within {max_steps} steps or time {max_time}")


def _strike(bm, st, t0, Phi, steps, tau_star, piece):
    fl = _fl()
    surf, d = bm.surfaces[-1], bm.directions[-1]
    T = piece
    if tau_star is None or not piece.contains(fl.arb(tau_star)):
        tau_star = float(piece.mid())
    for _ in range(3):  # τ̂ stays inside T, so ġ over T bounds ġ between τ̂ and every zero
        xs, _ = st.at(fl.arb(tau_star))
        g = surf.run(xs)[0]
        hull_T, _ = st.at(T)
        gdot = surf.run(hull_T)[1]
        if not (gdot * d > 0):
            raise NotProved("the guard's rate is not bounded away from zero at the strike")
        N = fl.arb(tau_star) - g / gdot
        if not N.overlaps(T):
            raise NotProved("interval Newton on the strike time left the step")
        T = N.intersection(T)
        tau_star = float(T.mid())
    if not fl.arb(st.h / 2, st.h / 2).contains(T):  # the remainder holds on [0, h] only
        raise NotProved("the strike time's enclosure is not inside its step")
    x_minus, V = st.at(T)
    return StrikeEnclosure(T=t0 + T, x_minus=x_minus, Phi=V * Phi, steps=steps)
