"""``prove``: a computer-assisted proof that a gait exists, is unique in a box, and is (un)stable.

    >>> import gaitcycle as gc
    >>> r = gc.prove(gc.models.simplest, params={"slope": 0.009}, gait="long")
    >>> r.verdict
    'proved-stable'

The steps (docs/proofs.md):

1. A float gait from ``find_gait`` gives the box centre ẑ (section coordinates).
2. The model's flow, guard, arming crossings, reset, chart and lift are read into SymPy from
   its own JAX functions and evaluated in Arb ball arithmetic (``balls``).
3. The stride is enclosed by a validated Taylor integrator with Lohner's QR and the C¹
   variational equations (``taylor``), the strike time by interval Newton with the arming
   rule proved on every step (``event``).
4. Krawczyk's test on F(z) = P(z) − z over Z = ẑ ± ρ, ρ = 1e-10, 1e-9, … up to 1e-5, the first
   box that passes: exactly one fixed point in Z (``krawczyk``).
5. Gershgorin discs of V⁻¹ DP(Z) V: all inside the unit disc (stable), or one outside and
   isolated (unstable), else undecided (``stability``).

Verdicts: ``proved-stable``, ``proved-unstable``, ``exists-stability-undecided``,
``not-proved``, each with its reason. A model whose functions cannot be read or evaluated
on balls, a multi-domain system or a period-k gait with k > 1 gets ``not-proved``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from collections.abc import Mapping

import numpy as np

from .stability import Disc

__all__ = ["Proof", "prove", "VERDICTS", "RADII"]

VERDICTS = ("proved-stable", "proved-unstable", "exists-stability-undecided", "not-proved")
RADII = (1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5)  # the section box radii tried, smallest first
WIDTH_BOUND = 1e-5  # the widest box (section coordinates) ``prove`` tries; reported widths stay below it


def _down(x: float) -> float:
    return float(np.nextafter(x, -np.inf))


def _up(x: float) -> float:
    return float(np.nextafter(x, np.inf))


@dataclass(frozen=True)
class Proof:
    """The outcome of ``prove``.

    ``box_midpoint``/``box_radius``: the proved box in the full post-impact state (the order
    of ``cycle --json``'s ``state``) — the fixed point's post-impact state lies in it;
    ``section_midpoint``/``section_radius``: the Krawczyk box Z in section coordinates;
    ``step_time``: (lo, hi) enclosing the gait's step time; ``multipliers``: Gershgorin discs
    holding the multipliers (section coordinates); ``float_state``, ``float_step_time``,
    ``float_multipliers``: the float gait the proof started from; ``order``: Taylor order;
    ``steps``: validated steps in the stride; ``seconds``: wall time.
    """

    model: str
    params: dict
    gait: str | None
    verdict: str
    reason: str
    state_names: tuple = ()
    section_names: tuple = ()
    box_midpoint: tuple = ()
    box_radius: tuple = ()
    section_midpoint: tuple = ()
    section_radius: tuple = ()
    step_time: tuple = ()
    multipliers: tuple = ()
    float_state: tuple = ()
    float_step_time: float = float("nan")
    float_multipliers: tuple = ()
    order: int = 0
    steps: int = 0
    seconds: float = 0.0
    attempts: tuple = field(default=())  # (radius, reason) of the boxes refused before the proved one

    @property
    def exists(self) -> bool:
        return self.verdict != "not-proved"

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "params": dict(self.params),
            "gait": self.gait,
            "verdict": self.verdict,
            "reason": self.reason,
            "state_names": list(self.state_names),
            "box": {"midpoint": list(self.box_midpoint), "radius": list(self.box_radius)},
            "section": {"names": list(self.section_names), "midpoint": list(self.section_midpoint),
                        "radius": list(self.section_radius)},
            "step_time": ({"lo": self.step_time[0], "hi": self.step_time[1]} if self.step_time else None),
            "multipliers": [d.to_dict() for d in self.multipliers],
            "float": {"state": list(self.float_state), "step_time": self.float_step_time,
                      "multipliers": [[float(np.real(v)), float(np.imag(v))] for v in self.float_multipliers]},
            "taylor_order": self.order,
            "steps": self.steps,
            "seconds": self.seconds,
        }

    def __str__(self) -> str:
        lines = [f"{self.model} ({self.gait or 'gait'}): {self.verdict}", f"  {self.reason}"]
        if self.box_midpoint:
            lines.append("  box:   " + ", ".join(f"{n}={m:+.12f} ± {r:.1e}" for n, m, r in
                                               zip(self.state_names, self.box_midpoint, self.box_radius)))
        if self.step_time:
            lo, hi = self.step_time
            lines.append(f"  step time in [{lo:.12f}, {hi:.12f}] (width {hi - lo:.1e})")
        for d in self.multipliers:
            lines.append(f"  multiplier disc: centre {d.center[0]:+.8f}{d.center[1]:+.8f}i, radius {d.radius:.1e}")
        lines.append(f"  Taylor order {self.order}, {self.steps} steps, {self.seconds:.2f} s")
        return "\n".join(lines)


def _refine(bm, zhat, jacobian, order, iterations=4):
    """ẑ improved by chord-Newton steps ẑ ← ẑ − C (P(ẑ) − ẑ), C = (DP_float − I)⁻¹ from the float
    gait, on the validated point stride (P(ẑ) to ~1e-13, where the float gait's integrator leaves
    ~1e-9): a better centre for the box, not a claim, so a failure keeps the last centre."""
    from .balls import NotEvaluable
    from .event import NotProved
    from .krawczyk import stride_enclosure

    m = len(zhat)
    try:
        C = np.linalg.inv(np.asarray(jacobian, dtype=float) - np.eye(m))
    except np.linalg.LinAlgError:
        return zhat
    if not np.all(np.isfinite(C)):
        return zhat
    z = np.array(zhat, dtype=float)
    for _ in range(iterations):
        try:
            st = stride_enclosure(bm, z, 0.0, order=order, point_only=True)
        except (NotProved, NotEvaluable, ZeroDivisionError, ValueError):
            break
        step = C @ (np.array([float(v.mid()) for v in st.P_center]) - z)
        z = z - step
        if np.max(np.abs(step)) <= 1e-15 * (1.0 + np.max(np.abs(z))):
            break
    return [float(v) for v in z]


def _not_proved(base, reason, t0, **kw):
    return Proof(**base, verdict="not-proved", reason=reason, seconds=time.perf_counter() - t0, **kw)


def prove(model, *, params: Mapping[str, float] | None = None, guess=None, gait: str | None = None,
          order: int = 20, radii=RADII) -> Proof:
    """Prove that ``model`` has a gait in a small box around the float gait, and decide its stability.

    ``params``, ``guess`` and ``gait`` are ``find_gait``'s (the float gait the box is centred on);
    ``order`` is the Taylor order; ``radii`` the section box radii tried, smallest first.
    Bad arguments raise ``UsageError``; every numerical outcome is a ``Proof`` with its verdict.
    """
    from ..cycles.gait import find_gait
    from ..errors import ComputationError, UsageError
    from .balls import NotEvaluable, ball_model
    from .krawczyk import existence
    from .stability import gershgorin, proves_stable, proves_unstable
    from .taylor import arb_context

    if not isinstance(order, int) or isinstance(order, bool) or not 4 <= order <= 60:
        raise UsageError(f"prove: order must be an integer in 4..60, got {order!r}", "e.g. order=20")
    radii = tuple(float(r) for r in radii)
    if not radii or not all(0 < r <= 1e-2 for r in radii):
        raise UsageError(f"prove: radii must be numbers in (0, 1e-2], got {radii!r}", "e.g. radii=(1e-10, 1e-8)")
    t0 = time.perf_counter()
    p = model.make_params(params)
    if gait is None and guess is None and model.gaits:
        gait = next(iter(model.gaits))  # find_gait's default: the model's first catalogued gait
    base = dict(model=model.name, params=p.as_floats(), gait=gait, state_names=tuple(model.state_names),
                section_names=tuple(model.section.names), order=order)
    try:
        bm = ball_model(model, p)
    except NotEvaluable as e:
        return _not_proved(base, f"the model cannot be evaluated on balls: {e.args[0]}", t0)
    try:
        g = find_gait(model, guess, params=p, gait=gait)
    except ComputationError as e:
        return _not_proved(base, f"no float gait to centre the box on: {e}", t0)
    floats = dict(float_state=tuple(float(v) for v in g.state), float_step_time=float(np.sum(g.step_times)),
                  float_multipliers=tuple(complex(v) for v in g.multipliers))
    if g.k != 1:
        return _not_proved(base, f"a period-{g.k} gait: the proof handles period-1 gaits", t0, **floats)
    zhat = [float(v) for v in np.asarray(g.section_state, dtype=float)]
    attempts = []
    with arb_context(order):
        zhat = _refine(bm, zhat, g.jacobian, order)
        for rho in radii:
            ex = existence(bm, zhat, rho, order=order)
            if ex.proved:
                break
            attempts.append((rho, ex.reason))
        else:
            return _not_proved(base, f"no box passed the Krawczyk test; at radius {radii[-1]:g}: {attempts[-1][1]}", t0,
                               attempts=tuple(attempts), **floats)
        st = ex.stride
        discs = gershgorin(st.DP)
    if proves_stable(discs):
        verdict, why = "proved-stable", "every multiplier disc lies inside the unit circle"
    elif proves_unstable(discs):
        verdict, why = "proved-unstable", "one multiplier disc lies outside the unit circle, isolated from the others"
    else:
        verdict, why = "exists-stability-undecided", "the multiplier discs do not decide stability"
    fixed = f"exactly one fixed point of the stride map in the box of radius {rho:g} (Krawczyk)"
    T = st.T_box
    return Proof(
        **base, verdict=verdict, reason=f"{fixed}; {why}",
        box_midpoint=tuple(float(v.mid()) for v in st.x_box),
        box_radius=tuple(_up(float(v.rad().upper())) for v in st.x_box),
        section_midpoint=tuple(zhat), section_radius=(rho,) * len(zhat),
        step_time=(_down(float(T.lower())), _up(float(T.upper()))),
        multipliers=tuple(discs), steps=st.steps, seconds=time.perf_counter() - t0,
        attempts=tuple(attempts), **floats)


__all__ += ["Disc", "WIDTH_BOUND"]
